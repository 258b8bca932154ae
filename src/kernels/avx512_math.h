// Vector maths shared by the AVX-512 kernels (few_row_matmul.cpp, few_row_attention.cpp,
// layer_norm.cpp, decoding.cpp, dropout.cpp). x86-64 only: include it inside
// `#if defined(__x86_64__)`.
#pragma once
#include <immintrin.h>

#include <cstdint>

// GCC 12's AVX-512 intrinsics start some results from _mm512_undefined_ps(), which its
// -Wmaybe-uninitialized (and, in the reductions, -Wuninitialized) reports at every use.
#if defined(__GNUC__) && !defined(__clang__)
#pragma GCC diagnostic ignored "-Wmaybe-uninitialized"
#pragma GCC diagnostic ignored "-Wuninitialized"
#endif

// The kernels are compiled for AVX-512 BF16 whatever the build's target;
// FewRowMatmul::supported() says whether they may run.
#define MS_AVX512_BF16 __attribute__((target("avx512f,avx512bw,avx512vl,avx512bf16")))

namespace ms::kernels::avx512 {

// e^x: 2^n · e^r with n = round(x / ln 2), |r| <= ln 2 / 2, e^r by its degree-6 Taylor
// polynomial (relative error below 2e-7, far inside a bfloat16 result's rounding).
// Clamped to [-88, 88]: e^-88 is 6e-39, not 0.
MS_AVX512_BF16 inline __m512 exp_ps(__m512 x) {
  x = _mm512_min_ps(_mm512_max_ps(x, _mm512_set1_ps(-88.0f)), _mm512_set1_ps(88.0f));
  const __m512 n = _mm512_roundscale_ps(_mm512_mul_ps(x, _mm512_set1_ps(1.44269504f)),
                                        _MM_FROUND_TO_NEAREST_INT | _MM_FROUND_NO_EXC);
  __m512 r = _mm512_fnmadd_ps(n, _mm512_set1_ps(0.693145751953125f), x);  // ln 2 in two parts
  r = _mm512_fnmadd_ps(n, _mm512_set1_ps(1.42860682e-6f), r);
  __m512 p = _mm512_set1_ps(1.0f / 720);
  for (const float c : {1.0f / 120, 1.0f / 24, 1.0f / 6, 0.5f, 1.0f, 1.0f}) p = _mm512_fmadd_ps(p, r, _mm512_set1_ps(c));
  return _mm512_scalef_ps(p, n);
}

// The first `count` of 16 lanes (none for count <= 0, all for count >= 16).
inline __mmask16 first_lanes(int64_t count) {
  return count >= 16 ? static_cast<__mmask16>(0xFFFF) : count <= 0 ? 0 : static_cast<__mmask16>((1u << count) - 1);
}

// 16 bfloat16 values (as uint16 bits) widened to float32, the first `lanes` of them read.
MS_AVX512_BF16 inline __m512 load_bfloat16(const uint16_t* from, __mmask16 lanes = 0xFFFF) {
  return _mm512_castsi512_ps(_mm512_slli_epi32(_mm512_cvtepu16_epi32(_mm256_maskz_loadu_epi16(lanes, from)), 16));
}

// 16 float32 values rounded to bfloat16 (to nearest, ties to even), the first `lanes` stored.
MS_AVX512_BF16 inline void store_bfloat16(uint16_t* to, __m512 values, __mmask16 lanes = 0xFFFF) {
  _mm256_mask_storeu_epi16(to, lanes, reinterpret_cast<__m256i>(_mm512_cvtneps_pbh(values)));
}

}  // namespace ms::kernels::avx512
