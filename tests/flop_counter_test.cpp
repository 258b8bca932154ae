// FlopCounter: the products LibTorch dispatches, forward and backward, against counts
// worked out by hand from the shapes.
#include "src/util/flop_counter.h"

#include <gtest/gtest.h>
#include <torch/torch.h>

#include "src/model/nn/precision.h"

namespace ms {
namespace {

TEST(FlopCounter, CountsALinearLayersForwardAndBothGradientProducts) {
  torch::nn::Linear linear(64, 32);
  const torch::Tensor x = torch::randn({8, 64}, torch::requires_grad());
  FlopCounter counter;
  linear(x).sum().backward();
  // Forward 8×64×32 (addmm); backward: input gradient 8×32×64, weight gradient 32×8×64.
  EXPECT_EQ(counter.flops(), 2.0 * 3 * 8 * 64 * 32);
}

TEST(FlopCounter, CountsEachProductOnceUnderBfloat16Autocast) {
  // Autocast runs a product it casts for as a second call inside the first.
  torch::nn::Linear linear(64, 32);
  const torch::Tensor x = torch::randn({8, 64}, torch::requires_grad());
  const torch::Tensor q = torch::randn({3, 5, 7}), k = torch::randn({3, 11, 7}), bias = torch::zeros({3, 1, 11});
  FlopCounter counter;
  {
    const model::PrecisionScope bfloat16(model::Precision::kBFloat16, c10::Device(c10::kCPU));
    torch::Tensor y = linear(x);
    torch::baddbmm(bias, q, k.transpose(1, 2));
    torch::bmm(q, k.transpose(1, 2));
    y.to(torch::kFloat).sum().backward();
  }
  EXPECT_EQ(counter.flops(), 2.0 * (3 * 8 * 64 * 32 + 2 * 3 * 5 * 7 * 11));
}

TEST(FlopCounter, CountsBatchedProductsOfTimeMajorInputs) {
  const torch::Tensor a = torch::randn({3, 5, 7}), b = torch::randn({3, 7, 11}), w = torch::randn({13, 7});
  FlopCounter counter;
  torch::bmm(a, b);
  torch::linear(a, w);  // (3, 5, 7) folded to one 15 × 7 × 13 product
  EXPECT_EQ(counter.flops(), 2.0 * (3 * 5 * 7 * 11 + 15 * 7 * 13));
}

TEST(FlopCounter, CountsConvolutionsAndOnlyTheGradientsAskedFor) {
  const torch::Tensor x = torch::randn({2, 4, 10});
  const torch::Tensor weight = torch::randn({6, 4, 3}, torch::requires_grad());
  FlopCounter counter;
  const torch::Tensor y = torch::conv1d(x, weight);  // (2, 6, 8): 96 outputs of 4 × 3 each
  EXPECT_EQ(counter.flops(), 2.0 * 96 * 12);
  y.sum().backward();  // the input needs no gradient: the weight's product only
  EXPECT_EQ(counter.flops(), 2.0 * 2 * 96 * 12);
}

TEST(FlopCounter, CountsStridedDilatedPaddedAndTransposedConvolutions) {
  const torch::Tensor x = torch::randn({2, 4, 17}), weight = torch::randn({6, 4, 3});
  FlopCounter counter;
  // Output length (17 + 2·1 − 2·2 − 1) / 2 + 1 = 8.
  const torch::Tensor y = torch::nn::functional::conv1d(
      x, weight, torch::nn::functional::Conv1dFuncOptions().stride(2).padding(1).dilation(2));
  ASSERT_EQ(y.size(2), 8);
  EXPECT_EQ(counter.flops(), 2.0 * 2 * 6 * 8 * 12);
  const double before = counter.flops();
  torch::conv_transpose1d(y, torch::randn({6, 4, 3}));  // every input element meets 4 × 3 weights
  EXPECT_EQ(counter.flops() - before, 2.0 * y.numel() * 12);
}

TEST(FlopCounter, CountsOnlyWhileItLivesAndOneAtATime) {
  const torch::Tensor a = torch::randn({4, 4});
  {
    FlopCounter counter;
    EXPECT_THROW(FlopCounter(), std::logic_error);
    torch::mm(a, a);
    EXPECT_EQ(counter.flops(), 2.0 * 64);
  }
  torch::mm(a, a);
  FlopCounter fresh;
  EXPECT_EQ(fresh.flops(), 0.0);
  torch::relu(a);
  EXPECT_EQ(fresh.flops(), 0.0) << "elementwise work is not counted";
}

}  // namespace
}  // namespace ms
