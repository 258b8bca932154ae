// src/model/nn/dropout.h on the kernel backend (kernels/fast_dropout.h): the mask's rate and scale, identity in eval mode, reproducible
// from LibTorch's seed, gradients through the kept elements only, in every float type.
#include <gtest/gtest.h>
#include <torch/torch.h>

#include <cmath>

#include "src/kernels/kernel_choice.h"
#include "src/model/nn/dropout.h"
#include "tests/test_support.h"

namespace ms::model {
namespace {

TEST(Dropout, ZeroesTheAskedFractionAndScalesTheRest) {
  torch::manual_seed(3);
  const torch::Tensor x = torch::rand({1000, 1001}) + 1.0;  // no zeros of its own; an odd count
  for (double p : {0.1, 0.2, 0.5}) {
    const torch::Tensor y = model::dropout(x, p, true);
    const double dropped = y.eq(0).to(torch::kDouble).mean().item<double>();
    EXPECT_NEAR(dropped, p, 0.002) << p;  // 1M draws: σ ≈ 0.0005
    const torch::Tensor kept = y.ne(0);
    EXPECT_TRUE(torch::allclose(y.masked_select(kept), x.masked_select(kept) / (1.0 - p), 1e-6, 0)) << p;
    // Independent along both axes: every row and every column drops p, within 5 σ of ~1000 draws.
    const double five_sigma = 5.0 * std::sqrt(p * (1.0 - p) / 1000.0);
    EXPECT_LT((y.eq(0).to(torch::kDouble).mean(0) - p).abs().max().item<double>(), five_sigma) << p;
    EXPECT_LT((y.eq(0).to(torch::kDouble).mean(1) - p).abs().max().item<double>(), five_sigma) << p;
  }
  EXPECT_TRUE(model::dropout(x, 0.2, false).is_same(x));
  EXPECT_TRUE(model::dropout(x, 0.0, true).is_same(x));
  EXPECT_TRUE(model::dropout(x, 1.0, true).eq(0).all().item<bool>());
  EXPECT_THROW(model::dropout(x, 1.5, true), c10::Error);
}

TEST(Dropout, SameSeedSameMaskAndGradientsOnlyThroughKeptElements) {
  const torch::Tensor x = torch::randn({64, 333}).abs() + 0.5;
  torch::manual_seed(11);
  const torch::Tensor a = model::dropout(x, 0.2, true);
  const torch::Tensor b = model::dropout(x, 0.2, true);
  torch::manual_seed(11);
  EXPECT_TRUE(torch::equal(model::dropout(x, 0.2, true), a));
  EXPECT_FALSE(torch::equal(a, b));  // the next call draws a new mask

  const torch::Tensor leaf = x.clone().requires_grad_(true);
  torch::manual_seed(11);
  model::dropout(leaf, 0.2, true).sum().backward();
  EXPECT_TRUE(torch::equal(leaf.grad().ne(0), a.ne(0)));
  EXPECT_TRUE(torch::allclose(leaf.grad().masked_select(a.ne(0)), torch::full({1}, 1.25), 1e-6, 0));

  Dropout module(0.2);
  module->eval();
  EXPECT_TRUE(module(x).is_same(x));
  module->train();
  torch::manual_seed(11);
  EXPECT_TRUE(torch::equal(module(x), a));
  EXPECT_TRUE(module->parameters().empty() && module->buffers().empty());  // checkpoints unchanged
}

// Each thread draws its part of the stream by its position in it: the same mask whatever
// the number of threads, for sizes that do and do not fill the last draw's four values.
TEST(Dropout, TheMaskDoesNotDependOnTheNumberOfThreads) {
  for (const int64_t n : {int64_t{1} << 18, int64_t{100003}}) {
    const torch::Tensor x = torch::ones({n});
    const auto [one, two] = test::on_one_then_two_threads([&] {
      torch::manual_seed(13);
      return model::dropout(x, 0.2, true);
    });
    EXPECT_TRUE(torch::equal(one, two)) << n;
    EXPECT_NEAR(one.eq(0).to(torch::kDouble).mean().item<double>(), 0.2, 0.005) << n;
  }
}

// The first 64 values' dropped positions and the count, as the one-thread scalar loop that
// drew the stream before the parallel and AVX-512 draws drew them for this seed; and the
// same mask in every type (double always takes the scalar loop, the others the AVX-512 one
// where the CPU has it), tails included.
TEST(Dropout, EveryPathDrawsTheSameStream) {
  if (!kernels::kernel_support().built) GTEST_SKIP() << "the SplitMix64 stream is the kernels' (-DMS_KERNELS=OFF)";
  std::vector<torch::Tensor> masks;
  for (const auto type : {torch::kDouble, torch::kFloat, torch::kBFloat16, torch::kHalf}) {
    torch::manual_seed(13);
    masks.push_back(model::dropout(torch::ones({100003}, type), 0.2, true).eq(0));
  }
  const torch::Tensor first = masks[0].slice(0, 0, 64).nonzero().flatten();
  EXPECT_TRUE(torch::equal(first, torch::tensor({2, 8, 13, 21, 27, 46, 52, 58, 61}, torch::kLong))) << first;
  EXPECT_EQ(masks[0].sum().item<int64_t>(), 19947);
  for (size_t i = 1; i < masks.size(); ++i) EXPECT_TRUE(torch::equal(masks[i], masks[0])) << i;
}

TEST(Dropout, KeepsTheInputsTypeIncludingBfloat16) {
  const torch::Tensor x = torch::ones({32, 17}, torch::kBFloat16);
  const torch::Tensor y = model::dropout(x, 0.2, true);
  EXPECT_EQ(y.scalar_type(), torch::kBFloat16);
  EXPECT_TRUE(torch::equal(y.masked_select(y.ne(0)).to(torch::kFloat), torch::full({1}, 1.25).expand({y.ne(0).sum().item<int64_t>()})));
  EXPECT_EQ(model::dropout(torch::ones({8}, torch::kDouble), 0.5, true).scalar_type(), torch::kDouble);
}

}  // namespace
}  // namespace ms::model
