#include "src/kernels/fast_dropout.h"

#include <ATen/Dispatch.h>
#include <ATen/Parallel.h>

#include <cmath>
#include <cstring>
#include <limits>
#include <type_traits>

#if defined(__x86_64__)
#include "src/kernels/avx512_math.h"
#endif

namespace ms::kernels {

namespace {

constexpr uint64_t kGolden = 0x9E3779B97F4A7C15ull, kMix1 = 0xBF58476D1CE4E5B9ull, kMix2 = 0x94D049BB133111EBull;

// SplitMix64's `call`-th output (from 1) of the stream seeded with `seed`: a counter-based
// generator, so threads can draw their parts of one stream independently.
uint64_t splitmix64(uint64_t seed, uint64_t call) {
  uint64_t z = seed + call * kGolden;
  z = (z ^ (z >> 30)) * kMix1;
  z = (z ^ (z >> 27)) * kMix2;
  return z ^ (z >> 31);
}

// The mask's values of groups [begin, end) (draw g gives values 4g .. 4g+3, the last group
// cut at n): zero where the draw's 16-bit field is below `drop_below`, else `scale`.
template <typename T>
void draw_groups(uint64_t seed, int64_t begin, int64_t end, int64_t n, uint32_t drop_below, T zero, T scale, T* out) {
  for (int64_t group = begin; group < end; ++group) {
    const uint64_t bits = splitmix64(seed, static_cast<uint64_t>(group) + 1);
    T* to = out + 4 * group;
    if (4 * group + 4 <= n) {  // unrolled: the loop with its bound check costs more than the draws
      to[0] = (bits & 0xFFFF) < drop_below ? zero : scale;
      to[1] = ((bits >> 16) & 0xFFFF) < drop_below ? zero : scale;
      to[2] = ((bits >> 32) & 0xFFFF) < drop_below ? zero : scale;
      to[3] = (bits >> 48) < drop_below ? zero : scale;
    } else {
      for (int64_t k = 0; 4 * group + k < n; ++k) to[k] = ((bits >> (16 * k)) & 0xFFFF) < drop_below ? zero : scale;
    }
  }
}

#if defined(__x86_64__)
bool has_avx512_dq() {
  static const bool has = __builtin_cpu_supports("avx512f") && __builtin_cpu_supports("avx512bw") &&
                          __builtin_cpu_supports("avx512dq");
  return has;
}

// draw_groups for 2- or 4-byte values, eight draws (32 values) a step: the eight 64-bit
// outputs read as 32 16-bit fields are the 32 values' fields in order (little-endian).
// Needs drop_below <= 0xFFFF (a 16-bit comparison).
template <typename T>
__attribute__((target("avx512f,avx512bw,avx512dq"))) void draw_groups_avx512(uint64_t seed, int64_t begin, int64_t end,
                                                                             int64_t n, uint32_t drop_below, T zero,
                                                                             T scale, T* out) {
  static_assert(sizeof(T) == 2 || sizeof(T) == 4, "16- or 32-bit values");
  using Bits = std::conditional_t<sizeof(T) == 2, uint16_t, uint32_t>;
  Bits zero_bits, scale_bits;
  std::memcpy(&zero_bits, &zero, sizeof(T));
  std::memcpy(&scale_bits, &scale, sizeof(T));
  const int64_t full_end = std::min(end, n / 4);
  const __m512i mix1 = _mm512_set1_epi64(static_cast<long long>(kMix1));
  const __m512i mix2 = _mm512_set1_epi64(static_cast<long long>(kMix2));
  const __m512i step = _mm512_set1_epi64(static_cast<long long>(8 * kGolden));
  const __m512i threshold = _mm512_set1_epi16(static_cast<short>(drop_below));
  const __m512i keep = sizeof(T) == 2 ? _mm512_set1_epi16(static_cast<short>(scale_bits))
                                      : _mm512_set1_epi32(static_cast<int>(scale_bits));
  const __m512i drop = sizeof(T) == 2 ? _mm512_set1_epi16(static_cast<short>(zero_bits))
                                      : _mm512_set1_epi32(static_cast<int>(zero_bits));
  const uint64_t first = seed + (static_cast<uint64_t>(begin) + 1) * kGolden;
  __m512i counter = _mm512_add_epi64(_mm512_set1_epi64(static_cast<long long>(first)),
                                     _mm512_mullo_epi64(_mm512_set_epi64(7, 6, 5, 4, 3, 2, 1, 0),
                                                        _mm512_set1_epi64(static_cast<long long>(kGolden))));
  int64_t group = begin;
  for (; group + 8 <= full_end; group += 8, counter = _mm512_add_epi64(counter, step)) {
    __m512i z = _mm512_mullo_epi64(_mm512_xor_si512(counter, _mm512_srli_epi64(counter, 30)), mix1);
    z = _mm512_mullo_epi64(_mm512_xor_si512(z, _mm512_srli_epi64(z, 27)), mix2);
    z = _mm512_xor_si512(z, _mm512_srli_epi64(z, 31));
    const __mmask32 dropped = _mm512_cmplt_epu16_mask(z, threshold);
    T* to = out + 4 * group;
    if constexpr (sizeof(T) == 2) {
      _mm512_storeu_si512(to, _mm512_mask_blend_epi16(dropped, keep, drop));
    } else {
      _mm512_storeu_si512(to, _mm512_mask_blend_epi32(static_cast<__mmask16>(dropped), keep, drop));
      _mm512_storeu_si512(to + 16, _mm512_mask_blend_epi32(static_cast<__mmask16>(dropped >> 16), keep, drop));
    }
  }
  draw_groups(seed, group, end, n, drop_below, zero, scale, out);
}
#endif

}  // namespace

torch::Tensor fast_dropout(const torch::Tensor& x, double p) {
  TORCH_CHECK(x.device().is_cpu() && p > 0 && p < 1, "fast_dropout: a CPU tensor and p in (0, 1)");
  // One draw from LibTorch's default generator seeds the stream (reproducible from the seed).
  const uint64_t seed = static_cast<uint64_t>(
      torch::randint(std::numeric_limits<int64_t>::max(), {1}, torch::TensorOptions().dtype(torch::kInt64))
          .item<int64_t>());
  const uint32_t drop_below = static_cast<uint32_t>(std::lround(p * 65536.0));
  torch::Tensor noise = torch::empty(x.sizes(), x.options().requires_grad(false));
  const int64_t n = noise.numel(), groups = (n + 3) / 4;  // four elements a draw
  AT_DISPATCH_FLOATING_TYPES_AND2(at::kBFloat16, at::kHalf, noise.scalar_type(), "ms_dropout", [&] {
    scalar_t* out = noise.data_ptr<scalar_t>();
    const scalar_t scale = static_cast<scalar_t>(1.0 / (1.0 - p)), zero = static_cast<scalar_t>(0);
    at::parallel_for(0, groups, 1 << 12, [&](int64_t begin, int64_t end) {
#if defined(__x86_64__)
      if constexpr (sizeof(scalar_t) <= 4) {
        if (has_avx512_dq() && drop_below <= 0xFFFF)
          return draw_groups_avx512(seed, begin, end, n, drop_below, zero, scale, out);
      }
#endif
      draw_groups(seed, begin, end, n, drop_below, zero, scale, out);
    });
  });
  return x * noise;
}

}  // namespace ms::kernels
