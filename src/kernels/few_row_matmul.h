// Bfloat16 products of a few rows by a large weight, for streaming: x (M, K) · Wᵀ + b with
// M up to a few dozen (the text encoder's 6-9 caption tokens, the transformers' 24-46
// guided rows, a decoder chunk's 2-8 frames). There the weight is read once per product
// and, across a model pass, from memory rather than cache, where oneDNN's kernels run far
// slower than on one hot weight. These kernels read the weight as one sequential stream,
// 32 columns at a time, prefetched 4 KB ahead, and keep 12 rows × 32 columns of float32
// sums in registers (AVX-512 BF16's vdpbf16ps), so a pass over many distinct weights runs
// near the hot-weight speed (docs/performance.md, "CPU kernels"). PackedMatmul
// (onednn_kernels.h) sends its products of at most kMaxRows rows here where the CPU has
// AVX-512 BF16.
#pragma once
#include <cstdint>
#include <vector>

#include "src/kernels/onednn_kernels.h"

namespace ms::kernels {

class FewRowMatmul {
 public:
  static constexpr int64_t kMaxRows = 64;

  // Whether the kernels run: this CPU has AVX-512 BF16 and the config's `kernels` allows
  // them (kernels/kernel_choice.h).
  static bool supported();
  // Whether this CPU has the instructions, whatever the config.
  static bool cpu_has_instructions();

  // `weight` (N, K) bfloat16 values (row-major, as uint16 bits), `bias` N float32 or null.
  FewRowMatmul(const uint16_t* weight, const float* bias, int64_t n, int64_t k);
  FewRowMatmul(const FewRowMatmul&) = delete;
  FewRowMatmul& operator=(const FewRowMatmul&) = delete;

  // out (M, N) = epilogue(x · Wᵀ + b) as bfloat16, x (M, K) bfloat16 rows, contiguous.
  void multiply(const uint16_t* x, int64_t m, Epilogue epilogue, uint16_t* out) const;
  // out (M, N) = residual + x · Wᵀ + b in float32; `out` may be `residual` (added in place).
  void multiply_plus(const uint16_t* x, int64_t m, const float* residual, float* out) const;

  // The weight's (N, K) bfloat16 values back, for kernels that want another layout.
  std::vector<uint16_t> unpacked() const;

 private:
  void run(const uint16_t* x, int64_t m, Epilogue epilogue, const float* residual, void* out) const;
  // Where row `i` of K, column `column` of N lies in the packed weight.
  int64_t packed_index(int64_t column, int64_t i) const;

  int64_t n_, k_, pairs_, blocks_;
  // Blocks of 32 columns, each (K/2 rounded up) pairs of rows of K by 32 columns by 2: the
  // order the kernels read, zero-padded past N and K; `packed_` is its first cache line.
  std::vector<uint16_t> storage_;
  const uint16_t* packed_ = nullptr;
  std::vector<float> bias_;  // N rounded up to 32, zero-padded (zeros without a bias)
};

}  // namespace ms::kernels
