// x · Wᵀ + b for inference on the CPU in bfloat16, with W reordered once into the layout
// oneDNN's matrix kernels read. Streaming multiplies a few dozen rows by large weights,
// and LibTorch's bfloat16 addmm reorders the whole weight on every call: at 24 rows that
// is about 40 % of the product (24 × 384 · 384 × 1152 took 92-110 µs, 57 µs packed).
// The packing is the same for any number of rows; one oneDNN primitive per row count and
// epilogue is kept. The activation or residual add that follows a product runs inside it
// (oneDNN's post-ops) on the float32 accumulator. Only with oneDNN's C++ API at build
// time (CMakeLists.txt); `available()` says.
#pragma once
#include <cstdint>
#include <memory>

namespace at {
class Tensor;
}

namespace ms::model {

// What the product's result goes through before it is stored.
enum class Epilogue {
  kNone,
  kGelu,       // GELU with erf, torch::gelu's default
  kQuickGelu,  // x · sigmoid(1.702 x), CLIP's
};

class PackedMatmul {
 public:
  // `weight` (N, K) (float32 or bfloat16: rounded to bfloat16), `bias` (N) or undefined
  // (added in float32). Throws std::runtime_error where oneDNN has no such product.
  PackedMatmul(const at::Tensor& weight, const at::Tensor& bias);
  ~PackedMatmul();
  PackedMatmul(const PackedMatmul&) = delete;
  PackedMatmul& operator=(const PackedMatmul&) = delete;

  // `x` (..., K) on the CPU, any floating type (read as bfloat16) -> epilogue(x · Wᵀ + b)
  // (..., N) in bfloat16, accumulated in float32. Not differentiable: for forward passes
  // without gradients.
  at::Tensor operator()(const at::Tensor& x, Epilogue epilogue = Epilogue::kNone) const;
  // residual + x · Wᵀ + b in float32, `residual` (..., N) (a transformer's residual stream).
  at::Tensor plus(const at::Tensor& x, const at::Tensor& residual) const;

  // Whether this build has oneDNN's API, so that weights can be packed.
  static bool available();

 private:
  struct State;
  std::unique_ptr<State> state_;
};

}  // namespace ms::model
