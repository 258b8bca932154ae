// Checks shared by the tests of the bfloat16 products (onednn_kernels_test.cpp,
// few_row_matmul_test.cpp): the exact product of the bfloat16-rounded operands, and a
// result within its rounding to bfloat16.
#pragma once
#include <gtest/gtest.h>
#include <torch/torch.h>

#include <cmath>

namespace ms::test {

inline torch::Tensor bfloat16_rounded(const torch::Tensor& x) { return x.to(torch::kBFloat16).to(torch::kDouble); }

// x · Wᵀ of the bfloat16-rounded operands in float64, plus a float32 bias where given.
inline torch::Tensor exact_product(const torch::Tensor& x, const torch::Tensor& weight, const torch::Tensor& bias) {
  torch::Tensor y = torch::matmul(bfloat16_rounded(x), bfloat16_rounded(weight).t());
  return bias.defined() ? y + bias.to(torch::kDouble) : y;
}

// A bfloat16 result within its rounding (2^-8 relative) of `expected`.
inline void expect_rounded_exact(const torch::Tensor& got, const torch::Tensor& expected) {
  ASSERT_EQ(got.scalar_type(), torch::kBFloat16);
  ASSERT_EQ(got.sizes(), expected.sizes());
  const torch::Tensor error = (got.to(torch::kDouble) - expected).abs();
  const torch::Tensor allowed = expected.abs() * std::ldexp(1.0, -8) + 1e-5;
  EXPECT_TRUE(error.le(allowed).all().item<bool>()) << "worst excess " << (error - allowed).max().item<double>();
}

}  // namespace ms::test
