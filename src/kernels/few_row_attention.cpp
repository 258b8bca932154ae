#include "src/kernels/few_row_attention.h"

#include <algorithm>
#include <cstring>
#include <limits>
#include <stdexcept>
#include <string>
#include <vector>

#include "src/kernels/few_row_matmul.h"
#include "src/kernels/kernel_team.h"

namespace ms::kernels {
namespace {

constexpr int64_t kLanes = 16;
// Work of at least this many floating-point operations goes to each thread: below it,
// waking a second thread costs more than it saves.
constexpr int64_t kWorkPerThread = 100'000;

// One thread's working copies of a head, reused from call to call.
struct Scratch {
  // kᵀ in vdpbf16ps's order: for each pair of the width, the pair's two values (one
  // 32-bit word) of every key, the keys zero-padded to whole registers.
  std::vector<int32_t> keys;
  std::vector<float> weights;  // (queries, padded keys): the scores, then the softmax
  std::vector<float> values;   // (keys, width) widened to float32
};

// The keys rounded up to whole registers: the width of a row of scores.
int64_t padded_keys(const FewRowAttentionShape& shape) { return (shape.keys + kLanes - 1) / kLanes * kLanes; }

struct Head {
  const uint16_t *q, *k, *v;
  const float* bias;  // null for none
  uint16_t* out;
};

}  // namespace
}  // namespace ms::kernels

#if defined(__x86_64__)
#include "src/kernels/avx512_math.h"

namespace ms::kernels {
namespace {

using avx512::exp_ps;
using avx512::first_lanes;

constexpr int kScoreRows = 8;   // query rows of a tile of scores: 8 registers of sums
constexpr int kMixRows = 6;     // query rows of a tile of the weighted sum of values ...
constexpr int kMixColumns = 4;  // ... by 4 registers of 16 columns: 24 registers

MS_AVX512_BF16 void pack_keys(const FewRowAttentionShape& shape, const HeadRows& k, const uint16_t* keys, Scratch& scratch) {
  const int64_t pairs = shape.width / 2, padded = padded_keys(shape);
  scratch.keys.resize(static_cast<size_t>(pairs * padded));
  int32_t* packed = scratch.keys.data();
  for (int64_t s = 0; s < shape.keys; ++s) {
    const uint16_t* row = keys + s * k.row_stride;
    for (int64_t p = 0; p < pairs; ++p) std::memcpy(packed + p * padded + s, row + 2 * p, 4);
  }
  for (int64_t p = 0; p < pairs; ++p)  // the padding keys
    std::fill(packed + p * padded + shape.keys, packed + (p + 1) * padded, 0);
}

// scale · q · kᵀ + bias for up to kScoreRows query rows from `first`, -inf past the keys.
MS_AVX512_BF16 void score_tile(const FewRowAttentionShape& shape, const HeadRows& q, const HeadBias* bias,
                               const Head& head, float scale, int64_t first, Scratch& scratch) {
  const int64_t pairs = shape.width / 2, padded = padded_keys(shape);
  const int64_t rows = std::min<int64_t>(kScoreRows, shape.queries - first);
  const __m512 minus_infinity = _mm512_set1_ps(-std::numeric_limits<float>::infinity());
  for (int64_t block = 0; block < padded; block += kLanes) {
    __m512 sums[kScoreRows];
    for (int r = 0; r < kScoreRows; ++r) sums[r] = _mm512_setzero_ps();
    for (int64_t p = 0; p < pairs; ++p) {
      const __m512bh keys = reinterpret_cast<__m512bh>(_mm512_loadu_si512(&scratch.keys[static_cast<size_t>(p * padded + block)]));
      for (int r = 0; r < kScoreRows; ++r)
        if (r < rows) {
          int32_t pair;
          std::memcpy(&pair, head.q + (first + r) * q.row_stride + 2 * p, 4);
          sums[r] = _mm512_dpbf16_ps(sums[r], reinterpret_cast<__m512bh>(_mm512_set1_epi32(pair)), keys);
        }
    }
    const __mmask16 lanes = first_lanes(shape.keys - block);
    for (int r = 0; r < kScoreRows; ++r)
      if (r < rows) {
        __m512 scores = _mm512_mul_ps(sums[r], _mm512_set1_ps(scale));
        if (head.bias)
          scores = _mm512_add_ps(scores, _mm512_maskz_loadu_ps(lanes, head.bias + (first + r) * bias->row_stride + block));
        _mm512_storeu_ps(&scratch.weights[static_cast<size_t>((first + r) * padded + block)],
                         _mm512_mask_mov_ps(minus_infinity, lanes, scores));
      }
  }
}

// The row of scores `w` (`padded` of them) replaced by its softmax; masked keys (-inf) get 0.
MS_AVX512_BF16 void softmax_row(float* w, int64_t padded) {
  const __m512 minus_infinity = _mm512_set1_ps(-std::numeric_limits<float>::infinity());
  __m512 maxima = minus_infinity;
  for (int64_t i = 0; i < padded; i += kLanes) maxima = _mm512_max_ps(maxima, _mm512_loadu_ps(w + i));
  const float maximum = _mm512_reduce_max_ps(maxima);
  if (maximum == -std::numeric_limits<float>::infinity()) {  // every key masked
    std::fill(w, w + padded, std::numeric_limits<float>::quiet_NaN());
    return;
  }
  __m512 sums = _mm512_setzero_ps();
  for (int64_t i = 0; i < padded; i += kLanes) {
    const __m512 scores = _mm512_loadu_ps(w + i);
    const __mmask16 kept = _mm512_cmp_ps_mask(scores, minus_infinity, _CMP_NEQ_OQ);
    const __m512 e = _mm512_maskz_mov_ps(kept, exp_ps(_mm512_sub_ps(scores, _mm512_set1_ps(maximum))));
    _mm512_storeu_ps(w + i, e);
    sums = _mm512_add_ps(sums, e);
  }
  const __m512 inverse = _mm512_set1_ps(1.0f / _mm512_reduce_add_ps(sums));
  for (int64_t i = 0; i < padded; i += kLanes) _mm512_storeu_ps(w + i, _mm512_mul_ps(_mm512_loadu_ps(w + i), inverse));
}

// Up to kMixRows query rows from `first` by up to kMixColumns registers of the width from
// `column`: weights · values, rounded to bfloat16 into the merged heads.
MS_AVX512_BF16 void mix_tile(const FewRowAttentionShape& shape, const Head& head, int64_t first, int64_t column,
                             const Scratch& scratch) {
  const int64_t padded = padded_keys(shape);
  const int64_t rows = std::min<int64_t>(kMixRows, shape.queries - first);
  const int64_t registers = std::min<int64_t>(kMixColumns, (shape.width - column) / kLanes);
  __m512 sums[kMixRows][kMixColumns];
  for (int r = 0; r < kMixRows; ++r)
    for (int c = 0; c < kMixColumns; ++c) sums[r][c] = _mm512_setzero_ps();
  for (int64_t s = 0; s < shape.keys; ++s) {
    const float* values = &scratch.values[static_cast<size_t>(s * shape.width + column)];
    __m512 v[kMixColumns];
    for (int c = 0; c < kMixColumns; ++c)
      if (c < registers) v[c] = _mm512_loadu_ps(values + c * kLanes);
    for (int r = 0; r < kMixRows; ++r)
      if (r < rows) {
        const __m512 weight = _mm512_set1_ps(scratch.weights[static_cast<size_t>((first + r) * padded + s)]);
        for (int c = 0; c < kMixColumns; ++c)
          if (c < registers) sums[r][c] = _mm512_fmadd_ps(weight, v[c], sums[r][c]);
      }
  }
  const int64_t out_row = shape.heads * shape.width;
  for (int r = 0; r < kMixRows; ++r)
    for (int c = 0; c < kMixColumns; ++c)
      if (r < rows && c < registers) avx512::store_bfloat16(head.out + (first + r) * out_row + column + c * kLanes, sums[r][c]);
}

MS_AVX512_BF16 void attend(const FewRowAttentionShape& shape, const HeadRows& q, const HeadRows& k, const HeadRows& v,
                           const HeadBias* bias, float scale, const Head& head, Scratch& scratch) {
  const int64_t padded = padded_keys(shape);
  pack_keys(shape, k, head.k, scratch);
  scratch.weights.resize(static_cast<size_t>(shape.queries * padded));
  for (int64_t first = 0; first < shape.queries; first += kScoreRows) score_tile(shape, q, bias, head, scale, first, scratch);
  for (int64_t t = 0; t < shape.queries; ++t) softmax_row(&scratch.weights[static_cast<size_t>(t * padded)], padded);
  scratch.values.resize(static_cast<size_t>(shape.keys * shape.width));
  for (int64_t s = 0; s < shape.keys; ++s)
    for (int64_t d = 0; d < shape.width; d += kLanes)
      _mm512_storeu_ps(&scratch.values[static_cast<size_t>(s * shape.width + d)],
                       avx512::load_bfloat16(head.v + s * v.row_stride + d));
  for (int64_t first = 0; first < shape.queries; first += kMixRows)
    for (int64_t column = 0; column < shape.width; column += kMixColumns * kLanes) mix_tile(shape, head, first, column, scratch);
}

}  // namespace
}  // namespace ms::kernels

#else
namespace ms::kernels {
namespace {
void attend(const FewRowAttentionShape&, const HeadRows&, const HeadRows&, const HeadRows&, const HeadBias*, float,
            const Head&, Scratch&) {
  throw std::logic_error("few_row_attention: no kernels on this architecture");
}
}  // namespace
}  // namespace ms::kernels
#endif

namespace ms::kernels {

bool few_row_attention_takes(const FewRowAttentionShape& shape) {
  return FewRowMatmul::supported() && shape.batch >= 0 && shape.heads >= 0 && shape.queries >= 0 && shape.keys >= 1 &&
         shape.width > 0 && shape.width % kLanes == 0;
}

void few_row_attention(const FewRowAttentionShape& shape, const HeadRows& q, const HeadRows& k, const HeadRows& v,
                       const HeadBias* bias, float scale, uint16_t* out) {
  if (!few_row_attention_takes(shape))
    throw std::invalid_argument("few_row_attention: needs AVX-512 BF16, at least one key and a head width that is a "
                                "multiple of 16, got a width of " + std::to_string(shape.width) + " and " +
                                std::to_string(shape.keys) + " keys");
  const int64_t work = 4 * shape.queries * shape.keys * shape.width;  // per head
  kernel_parallel_for(0, shape.batch * shape.heads, std::max<int64_t>(1, kWorkPerThread / std::max<int64_t>(work, 1)),
                      [&](int64_t begin, int64_t end) {
                        thread_local Scratch scratch;
                        for (int64_t i = begin; i < end; ++i) {
                          const int64_t b = i / shape.heads, h = i % shape.heads;
                          const Head head{q.data + b * q.batch_stride + h * q.head_stride,
                                          k.data + b * k.batch_stride + h * k.head_stride,
                                          v.data + b * v.batch_stride + h * v.head_stride,
                                          bias ? bias->data + b * bias->batch_stride + h * bias->head_stride : nullptr,
                                          out + (b * shape.queries * shape.heads + h) * shape.width};
                          attend(shape, q, k, v, bias, scale, head, scratch);
                        }
                      });
}

}  // namespace ms::kernels
