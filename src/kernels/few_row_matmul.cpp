#include "src/kernels/few_row_matmul.h"

#include <algorithm>
#include <array>
#include <cstdint>
#include <cstring>
#include <stdexcept>
#include <string>
#include <utility>

#include "src/kernels/kernel_choice.h"
#include "src/kernels/kernel_team.h"

namespace ms::kernels {
namespace {

constexpr int kRowsPerTile = 12;       // 12 rows × 2 registers of 16 columns: 24 of the 32 registers
constexpr int64_t kColumns = 32;       // per block
constexpr int64_t kPrefetchBytes = 4096;  // how far ahead of the kernel the weight stream is fetched

struct TileArguments {
  const uint16_t* x;  // the tile's first row
  int64_t k, pairs;
  const uint16_t* weights;  // the column block's
  const float* bias;        // the column block's first
  Epilogue epilogue;
  const float* residual;  // (M, N) or null
  void* out;              // (M, N)
  int64_t n, first_row, column;
  int64_t prefetch_bytes;  // how far ahead of `weights` the stream is fetched
};

}  // namespace
}  // namespace ms::kernels

#if defined(__x86_64__)
#include "src/kernels/avx512_math.h"

namespace ms::kernels {
namespace {

using avx512::exp_ps;
using avx512::first_lanes;

// erf(x) by Abramowitz and Stegun 7.1.26 (absolute error below 1.5e-7).
MS_AVX512_BF16 inline __m512 erf_ps(__m512 x) {
  const __m512 one = _mm512_set1_ps(1.0f), a = _mm512_abs_ps(x);
  const __m512 t = _mm512_div_ps(one, _mm512_fmadd_ps(_mm512_set1_ps(0.3275911f), a, one));
  __m512 p = _mm512_set1_ps(1.061405429f);
  for (const float c : {-1.453152027f, 1.421413741f, -0.284496736f, 0.254829592f}) p = _mm512_fmadd_ps(p, t, _mm512_set1_ps(c));
  p = _mm512_mul_ps(p, t);
  const __m512 y = _mm512_fnmadd_ps(p, exp_ps(_mm512_mul_ps(_mm512_sub_ps(_mm512_setzero_ps(), a), a)), one);
  const __m512i sign = _mm512_and_si512(_mm512_castps_si512(x), _mm512_set1_epi32(INT32_MIN));
  return _mm512_castsi512_ps(_mm512_or_si512(_mm512_castps_si512(y), sign));
}

MS_AVX512_BF16 inline __m512 activate(__m512 v, Epilogue epilogue) {
  switch (epilogue) {
    case Epilogue::kGelu:  // 0.5 v (1 + erf(v / √2))
      return _mm512_mul_ps(_mm512_mul_ps(_mm512_set1_ps(0.5f), v),
                           _mm512_add_ps(_mm512_set1_ps(1.0f), erf_ps(_mm512_mul_ps(v, _mm512_set1_ps(0.70710678f)))));
    case Epilogue::kQuickGelu:  // v / (1 + e^(-1.702 v))
      return _mm512_div_ps(v, _mm512_add_ps(_mm512_set1_ps(1.0f), exp_ps(_mm512_mul_ps(v, _mm512_set1_ps(-1.702f)))));
    case Epilogue::kNone: break;
  }
  return v;
}

// One pair of K's values for every row of the tile, both 16-column registers: `x` the
// tile's first row, `p` the pair (the last one, of a single value, where `Last`).
template <int Rows, bool Last>
MS_AVX512_BF16 inline void accumulate(__m512 (&sums)[Rows][2], const uint16_t* w, const uint16_t* x, int64_t k, int64_t p,
                                      int64_t prefetch_bytes) {
  const __m512bh w0 = reinterpret_cast<__m512bh>(_mm512_load_si512(w));
  const __m512bh w1 = reinterpret_cast<__m512bh>(_mm512_load_si512(w + 32));
  _mm_prefetch(reinterpret_cast<const char*>(w) + prefetch_bytes, _MM_HINT_T0);
  _mm_prefetch(reinterpret_cast<const char*>(w) + prefetch_bytes + 64, _MM_HINT_T0);
#pragma GCC unroll 12
  for (int r = 0; r < Rows; ++r) {
    int32_t pair = 0;
    if (Last)
      pair = x[r * k + k - 1];  // with a zero above it
    else
      std::memcpy(&pair, x + r * k + 2 * p, sizeof pair);
    const __m512bh xr = reinterpret_cast<__m512bh>(_mm512_set1_epi32(pair));
    sums[r][0] = _mm512_dpbf16_ps(sums[r][0], xr, w0);
    sums[r][1] = _mm512_dpbf16_ps(sums[r][1], xr, w1);
  }
}

// Rows × 32 columns of the product, summed in registers over K, then the epilogue.
template <int Rows>
MS_AVX512_BF16 void tile(const TileArguments& a) {
  __m512 sums[Rows][2];
  for (int r = 0; r < Rows; ++r) sums[r][0] = sums[r][1] = _mm512_setzero_ps();
  const int64_t whole = a.k / 2;
  for (int64_t p = 0; p < whole; ++p)
    accumulate<Rows, false>(sums, a.weights + p * 2 * kColumns, a.x, a.k, p, a.prefetch_bytes);
  if (whole < a.pairs)  // an odd K
    accumulate<Rows, true>(sums, a.weights + whole * 2 * kColumns, a.x, a.k, whole, a.prefetch_bytes);

  const std::array<__mmask16, 2> lanes = {first_lanes(a.n - a.column), first_lanes(a.n - a.column - 16)};
  for (int r = 0; r < Rows; ++r)
    for (int c = 0; c < 2; ++c) {
      const int64_t at = (a.first_row + r) * a.n + a.column + 16 * c;
      const __m512 v = _mm512_add_ps(sums[r][c], _mm512_loadu_ps(a.bias + 16 * c));
      if (a.residual) {
        _mm512_mask_storeu_ps(static_cast<float*>(a.out) + at, lanes[c],
                              _mm512_add_ps(v, _mm512_maskz_loadu_ps(lanes[c], a.residual + at)));
      } else {
        avx512::store_bfloat16(static_cast<uint16_t*>(a.out) + at, activate(v, a.epilogue), lanes[c]);
      }
    }
}

using Tile = void (*)(const TileArguments&);

template <size_t... Rows>
constexpr std::array<Tile, sizeof...(Rows)> tiles_of(std::index_sequence<Rows...>) {
  return {&tile<static_cast<int>(Rows) + 1>...};
}
constexpr std::array<Tile, kRowsPerTile> kTiles = tiles_of(std::make_index_sequence<kRowsPerTile>());

void run_tile(int64_t rows, const TileArguments& arguments) { kTiles[static_cast<size_t>(rows - 1)](arguments); }

}  // namespace

bool FewRowMatmul::cpu_has_instructions() {
  static const bool has = __builtin_cpu_supports("avx512bf16") && __builtin_cpu_supports("avx512bw") &&
                          __builtin_cpu_supports("avx512vl");
  return has;
}

bool FewRowMatmul::supported() { return cpu_has_instructions() && kernels_enabled(); }

}  // namespace ms::kernels

#else  // elsewhere PackedMatmul keeps oneDNN's kernels for every product
namespace ms::kernels {
namespace {
void run_tile(int64_t, const TileArguments&) { throw std::logic_error("FewRowMatmul: no kernels on this architecture"); }
}  // namespace
bool FewRowMatmul::cpu_has_instructions() { return false; }
bool FewRowMatmul::supported() { return false; }
}  // namespace ms::kernels
#endif

namespace ms::kernels {

FewRowMatmul::FewRowMatmul(const uint16_t* weight, const float* bias, int64_t n, int64_t k)
    : n_(n), k_(k), pairs_((k + 1) / 2), blocks_((n + kColumns - 1) / kColumns) {
  const int64_t values = blocks_ * pairs_ * 2 * kColumns;
  storage_.assign(static_cast<size_t>(values + 32), 0);  // one cache line more, to start on one
  const auto address = reinterpret_cast<uintptr_t>(storage_.data());
  uint16_t* packed = storage_.data() + (64 - address % 64) % 64 / sizeof(uint16_t);
  packed_ = packed;
  for (int64_t column = 0; column < n; ++column)
    for (int64_t i = 0; i < k; ++i) packed[packed_index(column, i)] = weight[column * k + i];
  bias_.assign(static_cast<size_t>(blocks_ * kColumns), 0.0f);
  if (bias) std::copy(bias, bias + n, bias_.begin());
}

int64_t FewRowMatmul::packed_index(int64_t column, int64_t i) const {
  return ((column / kColumns * pairs_ + i / 2) * kColumns + column % kColumns) * 2 + i % 2;
}

std::vector<uint16_t> FewRowMatmul::unpacked() const {
  std::vector<uint16_t> weight(static_cast<size_t>(n_ * k_));
  for (int64_t column = 0; column < n_; ++column)
    for (int64_t i = 0; i < k_; ++i) weight[column * k_ + i] = packed_[packed_index(column, i)];
  return weight;
}

void FewRowMatmul::multiply(const uint16_t* x, int64_t m, Epilogue epilogue, uint16_t* out) const {
  run(x, m, epilogue, nullptr, out);
}

void FewRowMatmul::multiply_plus(const uint16_t* x, int64_t m, const float* residual, float* out) const {
  run(x, m, Epilogue::kNone, residual, out);
}

void FewRowMatmul::run(const uint16_t* x, int64_t m, Epilogue epilogue, const float* residual, void* out) const {
  if (m < 0 || m > kMaxRows)
    throw std::invalid_argument("FewRowMatmul: at most " + std::to_string(kMaxRows) + " rows, got " + std::to_string(m));
  // The threads split the column blocks: each reads its share of the weight once.
  // The first row tile of a block streams its weights from memory, fetched a little
  // ahead; the later ones reread them from the cache while fetching the next block's, so
  // that memory keeps streaming while they compute.
  const int64_t block_bytes = pairs_ * 2 * kColumns * static_cast<int64_t>(sizeof(uint16_t));
  kernel_parallel_for(0, blocks_, /*grain_size=*/2, [&](int64_t begin, int64_t end) {
    for (int64_t block = begin; block < end; ++block)
      for (int64_t row = 0; row < m; row += kRowsPerTile) {
        const int64_t ahead = row == 0 ? kPrefetchBytes : block + 1 < end ? block_bytes : 0;
        const TileArguments arguments{x + row * k_, k_, pairs_, packed_ + block * pairs_ * 2 * kColumns,
                                      bias_.data() + block * kColumns, epilogue, residual, out, n_, row,
                                      block * kColumns, ahead};
        run_tile(std::min<int64_t>(kRowsPerTile, m - row), arguments);
      }
  });
}

}  // namespace ms::kernels
