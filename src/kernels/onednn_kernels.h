// oneDNN's CPU kernels for bfloat16 inference, where LibTorch's per-call overhead
// dominates the small products of streaming generation. Only with oneDNN's C++ API at
// build time (CMakeLists.txt); `PackedMatmul::available()` says.
//
// PackedMatmul: x · Wᵀ + b with W reordered once into the layout oneDNN's matrix kernels
// read. Streaming multiplies a few dozen rows by large weights,
// and LibTorch's bfloat16 addmm reorders the whole weight on every call, a large part of
// the product at a few dozen rows.
// The packing is the same for any number of rows; one oneDNN primitive per row count and
// epilogue is kept. The activation or residual add that follows a product runs inside it
// (oneDNN's post-ops) on the float32 accumulator. Products of at most
// FewRowMatmul::kMaxRows rows run on the kernels of few_row_matmul.h instead where the
// CPU has AVX-512 BF16 (oneDNN's layout is then packed at the first larger product).
//
// attention_core: softmax(scale · q · kᵀ + bias) · v in three oneDNN primitives, faster
// than LibTorch's baddbmm, softmax and bmm at streaming sizes (docs/performance.md,
// "CPU kernels"). The backend's attention hook (cpu_backend.h) runs it where
// few_row_attention.h's kernels do not take the shape.
#pragma once
#include <chrono>
#include <cstddef>
#include <cstdint>
#include <memory>

#include "src/model/nn/epilogue.h"

namespace at {
class Tensor;
}

namespace ms::kernels {

class FewRowMatmul;

using model::Epilogue;

class PackedMatmul {
 public:
  // `weight` (N, K) (float32 or bfloat16: rounded to bfloat16), `bias` (N) or undefined
  // (added in float32). Throws std::runtime_error where oneDNN has no such product.
  // `made_from`: the parameter `weight` was computed from, where it is not the parameter
  // itself or a view of it (which share its version counter).
  PackedMatmul(const at::Tensor& weight, const at::Tensor& bias);
  PackedMatmul(const at::Tensor& weight, const at::Tensor& bias, const at::Tensor& made_from);
  ~PackedMatmul();
  PackedMatmul(const PackedMatmul&) = delete;
  PackedMatmul& operator=(const PackedMatmul&) = delete;

  // `x` (..., K) on the CPU, any floating type (read as bfloat16) -> epilogue(x · Wᵀ + b)
  // (..., N) in bfloat16, accumulated in float32. Not differentiable: for forward passes
  // without gradients.
  at::Tensor operator()(const at::Tensor& x, Epilogue epilogue = Epilogue::kNone) const;
  // residual + x · Wᵀ + b in float32, `residual` (..., N) (a transformer's residual stream).
  at::Tensor plus(const at::Tensor& x, const at::Tensor& residual) const;
  // The few-row kernels (few_row_matmul.h) that multiply `rows` rows by this weight, or null
  // where they do not (more than FewRowMatmul::kMaxRows rows, a CPU without AVX-512 BF16):
  // for inference passes that keep their rows in their own buffers.
  const FewRowMatmul* few_row_kernels(int64_t rows) const;

  // The primitives (one per row count and epilogue) a weight keeps at most, the least
  // recently used dropped first, and how many it keeps now.
  static constexpr size_t kMaxCachedPrimitives = 64;
  size_t cached_primitives() const;

  // False once the weight's parameter or the bias has changed in place since packing (a
  // checkpoint loaded into the model, a training step): callers then multiply by the
  // parameters themselves. Tensors made in inference mode have no version to watch.
  bool is_current() const;

  // Whether this build has oneDNN's API, so that weights can be packed.
  static bool available();
  // `weight` and `bias` packed, or null where this build has no oneDNN or the weight is
  // not on the CPU (the callers then keep LibTorch's products).
  static std::shared_ptr<const PackedMatmul> for_inference(const at::Tensor& weight, const at::Tensor& bias);
  static std::shared_ptr<const PackedMatmul> for_inference(const at::Tensor& weight, const at::Tensor& bias,
                                                           const at::Tensor& made_from);

 private:
  struct State;
  std::unique_ptr<State> state_;
};

// `q` (N, T, D), `k` and `v` (N, S, D) on the CPU (read as bfloat16), `bias` (N, T or 1, S)
// (read as float32) or undefined -> (N, T, D) bfloat16, the softmax in float32. For forward
// passes without gradients; needs PackedMatmul::available().
at::Tensor attention_core(const at::Tensor& q, const at::Tensor& k, const at::Tensor& v, const at::Tensor& bias,
                          double scale);
// The attention shapes whose primitives are kept at most (least recently used dropped
// first), and how many are kept now.
constexpr size_t kMaxCachedAttentionShapes = 256;
size_t cached_attention_shapes();

// Seconds the calling thread has spent inside the inference kernels (the products and
// attention above, few_row_matmul.h's and few_row_attention.h's, from the call into them
// to their end), so that a benchmark can split its time into these kernels and everything
// around them. 0 in a build without oneDNN, which runs none of them.
double kernel_seconds_on_this_thread();

// Adds the time from its construction to its end to kernel_seconds_on_this_thread().
class KernelClock {
 public:
  KernelClock();
  ~KernelClock();
  KernelClock(const KernelClock&) = delete;
  KernelClock& operator=(const KernelClock&) = delete;

 private:
  std::chrono::steady_clock::time_point start_;
};

}  // namespace ms::kernels
