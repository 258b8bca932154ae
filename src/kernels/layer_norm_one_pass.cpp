#include "src/kernels/layer_norm_one_pass.h"

#include <cmath>
#include <cstdint>
#include <stdexcept>

#include "src/kernels/few_row_matmul.h"
#include "src/kernels/kernel_team.h"
#include "src/model/nn/precision.h"

#if defined(__x86_64__)
#include "src/kernels/avx512_math.h"
#endif

namespace ms::kernels {
namespace {

#if defined(__x86_64__)

using avx512::first_lanes;

MS_AVX512_BF16 inline __m512 load_lanes(const float* from, __mmask16 lanes) { return _mm512_maskz_loadu_ps(lanes, from); }
MS_AVX512_BF16 inline __m512 load_lanes(const uint16_t* from, __mmask16 lanes) {
  return avx512::load_bfloat16(from, lanes);
}

// Rows [begin, end) of `width` values normalised in float32 ((x - mean) / sqrt(var + eps),
// then · gamma + beta where given) and written as bfloat16 bits, 16 columns a vector; the
// sums run in four chains of vectors so that each add waits for a fourth of the row.
constexpr int kChains = 4;

MS_AVX512_BF16 inline float reduce(const __m512 (&chains)[kChains]) {
  return _mm512_reduce_add_ps(_mm512_add_ps(_mm512_add_ps(chains[0], chains[1]), _mm512_add_ps(chains[2], chains[3])));
}

template <typename In>
MS_AVX512_BF16 void normalise_row_range(const In* x, const float* gamma, const float* beta, int64_t begin, int64_t end,
                                        int64_t width, float eps, uint16_t* out) {
  const auto count = static_cast<float>(width);
  for (int64_t r = begin; r < end; ++r) {
    const In* in = x + r * width;
    __m512 sums[kChains] = {_mm512_setzero_ps(), _mm512_setzero_ps(), _mm512_setzero_ps(), _mm512_setzero_ps()};
    for (int64_t i = 0; i < width; i += 16 * kChains)
      for (int c = 0; c < kChains; ++c)
        sums[c] = _mm512_add_ps(sums[c], load_lanes(in + i + 16 * c, first_lanes(width - i - 16 * c)));
    const __m512 mean = _mm512_set1_ps(reduce(sums) / count);
    __m512 squares[kChains] = {_mm512_setzero_ps(), _mm512_setzero_ps(), _mm512_setzero_ps(), _mm512_setzero_ps()};
    for (int64_t i = 0; i < width; i += 16 * kChains)
      for (int c = 0; c < kChains; ++c) {
        const __mmask16 lanes = first_lanes(width - i - 16 * c);
        const __m512 d = _mm512_maskz_sub_ps(lanes, load_lanes(in + i + 16 * c, lanes), mean);
        squares[c] = _mm512_fmadd_ps(d, d, squares[c]);
      }
    const __m512 scale = _mm512_set1_ps(1.0f / std::sqrt(reduce(squares) / count + eps));
    uint16_t* o = out + r * width;
    for (int64_t i = 0; i < width; i += 16) {
      const __mmask16 lanes = first_lanes(width - i);
      __m512 y = _mm512_mul_ps(_mm512_sub_ps(load_lanes(in + i, lanes), mean), scale);
      if (gamma) y = _mm512_fmadd_ps(y, _mm512_maskz_loadu_ps(lanes, gamma + i), _mm512_maskz_loadu_ps(lanes, beta + i));
      avx512::store_bfloat16(o + i, y, lanes);
    }
  }
}

#else  // elsewhere forward_for_products keeps LibTorch's layer norm
template <typename In>
void normalise_row_range(const In*, const float*, const float*, int64_t, int64_t, int64_t, float, uint16_t*) {
  throw std::logic_error("LayerNorm: no one-pass kernel on this architecture");
}
#endif

template <typename In>
void run_one_pass(const model::LayerNormImpl& norm, const In* x, int64_t rows, uint16_t* out) {
  const bool affine = norm.options.elementwise_affine();
  const float* gamma = affine ? norm.weight.data_ptr<float>() : nullptr;
  const float* beta = affine ? norm.bias.data_ptr<float>() : nullptr;
  const int64_t width = norm.options.normalized_shape()[0];
  const auto eps = static_cast<float>(norm.options.eps());
  kernel_parallel_for(0, rows, 16, [&](int64_t begin, int64_t end) {
    normalise_row_range(x, gamma, beta, begin, end, width, eps, out);
  });
}

}  // namespace

bool normalises_in_one_pass(const model::LayerNormImpl& norm, const torch::Tensor& input) {
  const bool affine = norm.options.elementwise_affine();
  const bool records_gradient =
      torch::GradMode::is_enabled() &&
      (input.requires_grad() || (affine && (norm.weight.requires_grad() || norm.bias.requires_grad())));
  return FewRowMatmul::supported() && input.is_cpu() && model::products_in_bfloat16(input) && !records_gradient &&
         norm.options.normalized_shape().size() == 1 && input.dim() >= 1 && norm.options.normalized_shape()[0] > 0 &&
         input.size(-1) == norm.options.normalized_shape()[0] &&
         (input.scalar_type() == at::kFloat || input.scalar_type() == at::kBFloat16) &&
         (!affine || (norm.weight.scalar_type() == at::kFloat && norm.weight.is_contiguous() &&
                      norm.bias.scalar_type() == at::kFloat && norm.bias.is_contiguous()));
}

torch::Tensor normalise_in_one_pass(const model::LayerNormImpl& norm, const torch::Tensor& input) {
  if (!normalises_in_one_pass(norm, input)) return {};
  const torch::Tensor x = input.contiguous();
  torch::Tensor out = torch::empty(x.sizes(), x.options().dtype(at::kBFloat16));
  auto* bits = reinterpret_cast<uint16_t*>(out.data_ptr<at::BFloat16>());
  const int64_t rows = x.numel() / norm.options.normalized_shape()[0];
  if (x.scalar_type() == at::kFloat)
    run_one_pass(norm, x.data_ptr<float>(), rows, bits);
  else
    run_one_pass(norm, reinterpret_cast<const uint16_t*>(x.data_ptr<at::BFloat16>()), rows, bits);
  return out;
}

void normalise_rows(const model::LayerNormImpl& norm, const float* x, int64_t rows, uint16_t* out) {
  run_one_pass(norm, x, rows, out);
}

}  // namespace ms::kernels
