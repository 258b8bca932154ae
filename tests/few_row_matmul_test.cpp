// The few-row bfloat16 kernels (src/kernels/few_row_matmul.h): x · Wᵀ + b of the bfloat16
// operands summed in float32, through each epilogue, for every tile height, column
// remainder and odd K, on one thread or split over two.
#include "src/kernels/few_row_matmul.h"

#include <gtest/gtest.h>
#include <torch/torch.h>

#include <cstring>
#include <vector>

#include "src/kernels/kernel_team.h"
#include "tests/bfloat16_products.h"
#include "tests/test_support.h"

namespace ms::kernels {
namespace {

using namespace ms::model;

// bfloat16 bits of a float32 tensor, rounded to nearest even as LibTorch rounds.
std::vector<uint16_t> bits(const torch::Tensor& x) {
  const torch::Tensor b = x.to(torch::kBFloat16).contiguous();
  std::vector<uint16_t> out(static_cast<size_t>(b.numel()));
  std::memcpy(out.data(), b.data_ptr(), out.size() * sizeof(uint16_t));
  return out;
}

torch::Tensor from_bits(const std::vector<uint16_t>& values, int64_t rows, int64_t columns) {
  torch::Tensor t = torch::empty({rows, columns}, torch::kBFloat16);
  std::memcpy(t.data_ptr(), values.data(), values.size() * sizeof(uint16_t));
  return t;
}

struct Problem {
  torch::Tensor x, weight, bias;
  std::vector<uint16_t> x_bits, weight_bits;
  torch::Tensor exact;  // float64 product of the bfloat16 operands, plus the bias
};

Problem problem(int64_t m, int64_t n, int64_t k, bool with_bias, double scale = 1) {
  Problem p;
  p.x = torch::randn({m, k}) * scale;
  p.weight = torch::randn({n, k});
  p.bias = with_bias ? torch::randn({n}) : torch::Tensor();
  p.x_bits = bits(p.x);
  p.weight_bits = bits(p.weight);
  p.exact = test::exact_product(p.x, p.weight, p.bias);
  return p;
}

using test::expect_rounded_exact;

torch::Tensor multiply(const FewRowMatmul& kernels, const Problem& p, Epilogue epilogue) {
  const int64_t m = p.x.size(0), n = p.weight.size(0);
  std::vector<uint16_t> out(static_cast<size_t>(m * n), 0xFFFF);  // NaN bits: every value must be written
  kernels.multiply(p.x_bits.data(), m, epilogue, out.data());
  return from_bits(out, m, n);
}

TEST(FewRowMatmul, IsTheBfloat16ProductForEveryTileHeightColumnRemainderAndOddK) {
  if (!FewRowMatmul::supported()) GTEST_SKIP() << "this CPU has no AVX-512 BF16";
  torch::manual_seed(11);
  for (const int64_t n : {1, 16, 17, 32, 33, 70})
    for (const int64_t k : {1, 2, 3, 24, 77}) {
      const Problem p = problem(FewRowMatmul::kMaxRows, n, k, /*with_bias=*/n % 2 == 0);
      const FewRowMatmul kernels(p.weight_bits.data(), p.bias.defined() ? p.bias.data_ptr<float>() : nullptr, n, k);
      // Every tile height of 1 to 12 rows, and several tiles.
      std::vector<int64_t> heights = {24, 46, FewRowMatmul::kMaxRows};
      for (int64_t m = 1; m <= 13; ++m) heights.push_back(m);
      for (const int64_t m : heights) {
        SCOPED_TRACE(testing::Message() << m << " x " << k << " · " << k << " x " << n);
        Problem rows = p;
        rows.x = p.x.narrow(0, 0, m);
        rows.x_bits.resize(static_cast<size_t>(m * k));
        expect_rounded_exact(multiply(kernels, rows, Epilogue::kNone), p.exact.narrow(0, 0, m));
      }
    }
}

TEST(FewRowMatmul, RunsEachEpilogueAndTheFloat32ResidualAddOnTheFloat32Sums) {
  if (!FewRowMatmul::supported()) GTEST_SKIP() << "this CPU has no AVX-512 BF16";
  torch::manual_seed(12);
  const int64_t m = 24, n = 48, k = 40;
  const Problem p = problem(m, n, k, true, /*scale=*/3);  // values out to about ±60: the activations' tails and middle
  const FewRowMatmul kernels(p.weight_bits.data(), nullptr, n, k);
  const torch::Tensor product = p.exact - p.bias.to(torch::kDouble);  // kernels without the bias
  expect_rounded_exact(multiply(kernels, p, Epilogue::kGelu), torch::gelu(product));
  expect_rounded_exact(multiply(kernels, p, Epilogue::kQuickGelu), product * torch::sigmoid(1.702 * product));

  const FewRowMatmul with_bias(p.weight_bits.data(), p.bias.data_ptr<float>(), n, k);
  const torch::Tensor residual = torch::randn({m, n}) * 100;
  std::vector<float> out(static_cast<size_t>(m * n));
  with_bias.multiply_plus(p.x_bits.data(), m, residual.data_ptr<float>(), out.data());
  const torch::Tensor sum = torch::from_blob(out.data(), {m, n}, torch::kFloat).to(torch::kDouble);
  // The sum stays float32: no rounding of the product to bfloat16 before the add.
  EXPECT_LT((sum - (p.exact + residual.to(torch::kDouble))).abs().max().item<double>(), 1e-4);
}

TEST(FewRowMatmul, GivesTheSameValuesOnTwoThreadsAndKeepsTheWeightExactly) {
  if (!FewRowMatmul::supported()) GTEST_SKIP() << "this CPU has no AVX-512 BF16";
  torch::manual_seed(13);
  const int64_t m = 24, n = 1000, k = 383;
  const Problem p = problem(m, n, k, true);
  const FewRowMatmul kernels(p.weight_bits.data(), p.bias.data_ptr<float>(), n, k);
  EXPECT_EQ(kernels.unpacked(), p.weight_bits);
  const auto [one, two] = test::on_one_then_two_threads([&] { return multiply(kernels, p, Epilogue::kGelu); });
  EXPECT_TRUE(torch::equal(one, two));  // each column block is one thread's, whole
#ifndef __clang__  // clang builds compile it without OpenMP (CMakeLists.txt says why)
  EXPECT_TRUE(kernels_split_over_threads()) << "kernel_team.cpp compiled without OpenMP";
#endif
  expect_rounded_exact(one, torch::gelu(p.exact));
  std::vector<uint16_t> out(static_cast<size_t>((FewRowMatmul::kMaxRows + 1) * n));
  EXPECT_THROW(kernels.multiply(p.x_bits.data(), FewRowMatmul::kMaxRows + 1, Epilogue::kNone, out.data()),
               std::invalid_argument);
}

}  // namespace
}  // namespace ms::kernels
