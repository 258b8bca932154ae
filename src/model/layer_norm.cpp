#include "src/model/layer_norm.h"

#include <ATen/Parallel.h>

#include <cmath>
#include <cstring>
#include <type_traits>
#include <vector>

#include "src/model/precision.h"

namespace ms::model {
namespace {

// float -> bfloat16 bits, rounded to nearest even as c10::BFloat16 rounds (NaN stays NaN),
// without a branch the loop below could not vectorise.
inline uint16_t bfloat16_bits(float value) {
  uint32_t bits;
  std::memcpy(&bits, &value, sizeof bits);
  return value != value ? uint16_t{0x7FC0} : static_cast<uint16_t>((bits + 0x7FFFu + ((bits >> 16) & 1u)) >> 16);
}

inline float as_float(float value) { return value; }
inline float as_float(uint16_t bfloat16) {  // a bfloat16 is a float32's upper half
  const uint32_t bits = static_cast<uint32_t>(bfloat16) << 16;
  float value;
  std::memcpy(&value, &bits, sizeof value);
  return value;
}

// Rows [begin, end) of `width` values normalised in float32 ((x - mean) / sqrt(var + eps),
// then · gamma + beta where given) and written as bfloat16 bits. The sums run in 16
// independent lanes so that they vectorise; inlined into one function per input type,
// each compiled once per instruction set and chosen when the program loads (24 rows of
// 384 on the AVX-512 machine of the README's benchmarks: 6 µs with SSE2 alone, 3.5 µs
// with AVX-512). Clang takes target_clones on plain functions only.
constexpr int64_t kLanes = 16;

template <typename In>
__attribute__((always_inline)) inline void normalise_rows(const In* x, const float* gamma, const float* beta,
                                                          int64_t begin, int64_t end, int64_t width, float eps,
                                                          uint16_t* out) {
  std::vector<float> row(static_cast<size_t>(width));
  float* centred = row.data();
  const int64_t whole = width / kLanes * kLanes;
  for (int64_t r = begin; r < end; ++r) {
    const In* in = x + r * width;
    float lanes[kLanes] = {};
    for (int64_t i = 0; i < whole; i += kLanes)
      for (int64_t j = 0; j < kLanes; ++j) lanes[j] += centred[i + j] = as_float(in[i + j]);
    float sum = 0;
    for (int64_t i = whole; i < width; ++i) sum += centred[i] = as_float(in[i]);
    for (float lane : lanes) sum += lane;
    const float mean = sum / static_cast<float>(width);

    float squares_lanes[kLanes] = {};
    for (int64_t i = 0; i < whole; i += kLanes)
      for (int64_t j = 0; j < kLanes; ++j) {
        const float d = centred[i + j] -= mean;
        squares_lanes[j] += d * d;
      }
    float squares = 0;
    for (int64_t i = whole; i < width; ++i) {
      const float d = centred[i] -= mean;
      squares += d * d;
    }
    for (float lane : squares_lanes) squares += lane;
    const float scale = 1.0f / std::sqrt(squares / static_cast<float>(width) + eps);

    uint16_t* o = out + r * width;
    if (gamma)
      for (int64_t i = 0; i < width; ++i) o[i] = bfloat16_bits(centred[i] * scale * gamma[i] + beta[i]);
    else
      for (int64_t i = 0; i < width; ++i) o[i] = bfloat16_bits(centred[i] * scale);
  }
}

#define MS_EACH_INSTRUCTION_SET __attribute__((target_clones("avx512f", "avx2", "default")))

MS_EACH_INSTRUCTION_SET void normalise_float_rows(const float* x, const float* gamma, const float* beta, int64_t begin,
                                                  int64_t end, int64_t width, float eps, uint16_t* out) {
  normalise_rows(x, gamma, beta, begin, end, width, eps, out);
}

MS_EACH_INSTRUCTION_SET void normalise_bfloat16_rows(const uint16_t* x, const float* gamma, const float* beta,
                                                     int64_t begin, int64_t end, int64_t width, float eps,
                                                     uint16_t* out) {
  normalise_rows(x, gamma, beta, begin, end, width, eps, out);
}

}  // namespace

torch::Tensor LayerNormImpl::forward(const torch::Tensor& input) {
  return torch::nn::LayerNormImpl::forward(at_least_float32(input));
}

bool LayerNormImpl::normalises_in_one_pass(const torch::Tensor& input) const {
  const bool affine = options.elementwise_affine();
  const bool records_gradient =
      torch::GradMode::is_enabled() &&
      (input.requires_grad() || (affine && (weight.requires_grad() || bias.requires_grad())));
  return input.is_cpu() && products_in_bfloat16(input) && !records_gradient && options.normalized_shape().size() == 1 &&
         input.dim() >= 1 && options.normalized_shape()[0] > 0 && input.size(-1) == options.normalized_shape()[0] &&
         (input.scalar_type() == at::kFloat || input.scalar_type() == at::kBFloat16) &&
         (!affine || (weight.scalar_type() == at::kFloat && weight.is_contiguous() && bias.scalar_type() == at::kFloat &&
                      bias.is_contiguous()));
}

template <typename In>
void LayerNormImpl::run_one_pass(const In* x, int64_t rows, uint16_t* out) const {
  const bool affine = options.elementwise_affine();
  const float* gamma = affine ? weight.data_ptr<float>() : nullptr;
  const float* beta = affine ? bias.data_ptr<float>() : nullptr;
  const int64_t width = options.normalized_shape()[0];
  const auto eps = static_cast<float>(options.eps());
  at::parallel_for(0, rows, 16, [&](int64_t begin, int64_t end) {
    if constexpr (std::is_same_v<In, float>)
      normalise_float_rows(x, gamma, beta, begin, end, width, eps, out);
    else
      normalise_bfloat16_rows(x, gamma, beta, begin, end, width, eps, out);
  });
}

torch::Tensor LayerNormImpl::forward_for_products(const torch::Tensor& input) {
  if (!normalises_in_one_pass(input)) return forward(input);
  const torch::Tensor x = input.contiguous();
  torch::Tensor out = torch::empty(x.sizes(), x.options().dtype(at::kBFloat16));
  auto* bits = reinterpret_cast<uint16_t*>(out.data_ptr<at::BFloat16>());
  const int64_t rows = x.numel() / options.normalized_shape()[0];
  if (x.scalar_type() == at::kFloat)
    run_one_pass(x.data_ptr<float>(), rows, bits);
  else
    run_one_pass(reinterpret_cast<const uint16_t*>(x.data_ptr<at::BFloat16>()), rows, bits);
  return out;
}

void LayerNormImpl::normalise_rows(const float* x, int64_t rows, uint16_t* out) const { run_one_pass(x, rows, out); }

}  // namespace ms::model
