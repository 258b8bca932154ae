// Products on weights packed once for bfloat16 CPU inference (src/kernels/onednn_kernels.h,
// src/model/nn/linear.h): x · Wᵀ + b of the bfloat16-rounded operands, accumulated in
// float32, for any row count and input shape; Linear uses the packed copy only where no
// gradient is recorded and the products run in bfloat16.
#include "src/kernels/onednn_kernels.h"
#include "src/kernels/cpu_backend.h"

#include <gtest/gtest.h>
#include <torch/torch.h>

#include <limits>

#include "src/kernels/few_row_matmul.h"
#include "src/model/nn/linear.h"
#include "src/model/nn/precision.h"
#include "tests/bfloat16_products.h"

namespace ms::kernels {
namespace {

using namespace ms::model;

const c10::Device kCpu(c10::kCPU);

using test::bfloat16_rounded;
using test::exact_product;
using test::expect_rounded_exact;

TEST(PackedMatmul, IsTheBfloat16ProductPlusAFloat32BiasForEveryRowCountAndShape) {
  if (!PackedMatmul::available()) GTEST_SKIP() << "built without oneDNN's API (libdnnl-dev)";
  torch::manual_seed(3);
  const torch::Tensor weight = torch::randn({40, 24}), bias = torch::randn({40}) * 10;
  const PackedMatmul with_bias(weight, bias), without_bias(weight, torch::Tensor());
  // Row counts seen for the first time and again (one oneDNN primitive per count).
  for (int64_t rows : {1, 3, 24, 3, 77}) {
    const torch::Tensor x = torch::randn({rows, 24});
    expect_rounded_exact(with_bias(x), exact_product(x, weight, bias));
    expect_rounded_exact(without_bias(x), exact_product(x, weight, torch::Tensor()));
  }
  const torch::Tensor batch = torch::randn({2, 5, 24});
  expect_rounded_exact(with_bias(batch), exact_product(batch, weight, bias));
  // A bfloat16 input and a non-contiguous one read the same values.
  const torch::Tensor x = torch::randn({24, 6}).t();
  expect_rounded_exact(with_bias(x.to(torch::kBFloat16)), exact_product(x, weight, bias));
  expect_rounded_exact(with_bias(x), exact_product(x, weight, bias));
  EXPECT_EQ(with_bias(torch::randn({0, 24})).sizes(), (std::vector<int64_t>{0, 40}));
  EXPECT_THROW(with_bias(torch::randn({3, 23})), c10::Error);
}

TEST(PackedMatmul, RunsTheActivationOrTheResidualAddOnTheFloat32Accumulator) {
  if (!PackedMatmul::available()) GTEST_SKIP() << "built without oneDNN's API (libdnnl-dev)";
  torch::manual_seed(5);
  const torch::Tensor weight = torch::randn({40, 24}), bias = torch::randn({40});
  const PackedMatmul packed(weight, bias);
  const torch::Tensor x = torch::randn({2, 7, 24}), y = exact_product(x, weight, bias);
  expect_rounded_exact(packed(x, Epilogue::kGelu), torch::gelu(y));
  expect_rounded_exact(packed(x, Epilogue::kQuickGelu), y * torch::sigmoid(1.702 * y));
  // The residual stream stays float32: no rounding of the product to bfloat16 before the add.
  const torch::Tensor residual = torch::randn({2, 7, 40}) * 100;
  const torch::Tensor sum = packed.plus(x, residual);
  ASSERT_EQ(sum.scalar_type(), torch::kFloat);
  ASSERT_EQ(sum.sizes(), residual.sizes());
  EXPECT_LT((sum.to(torch::kDouble) - (y + residual.to(torch::kDouble))).abs().max().item<double>(), 1e-4);
  EXPECT_THROW(packed.plus(x, torch::randn({2, 6, 40})), c10::Error);
}

TEST(PackedMatmul, KeepsABoundedNumberOfPrimitivesAndRemakesEvictedOnes) {
  if (!PackedMatmul::available()) GTEST_SKIP() << "built without oneDNN's API (libdnnl-dev)";
  torch::manual_seed(8);
  const torch::Tensor weight = torch::randn({16, 8}), bias = torch::randn({16});
  const PackedMatmul packed(weight, bias);
  const auto check = [&](int64_t rows) {
    const torch::Tensor x = torch::randn({rows, 8});
    expect_rounded_exact(packed(x), exact_product(x, weight, bias));
  };
  // Products of few rows run on FewRowMatmul where the CPU has it, without primitives.
  const bool few_row_kernels = FewRowMatmul::supported();
  check(5);
  EXPECT_EQ(packed.cached_primitives(), few_row_kernels ? 0u : 1u);
  const int64_t first = few_row_kernels ? FewRowMatmul::kMaxRows + 1 : 1;
  check(first);
  check(first);
  EXPECT_EQ(packed.cached_primitives(), few_row_kernels ? 1u : 2u);  // one per row count, made once
  const int64_t last = first + static_cast<int64_t>(PackedMatmul::kMaxCachedPrimitives) + 8;
  for (int64_t rows = first; rows <= last; ++rows) check(rows);
  EXPECT_EQ(packed.cached_primitives(), PackedMatmul::kMaxCachedPrimitives);
  check(first);  // dropped as the least recently used, made again
  check(last);
  EXPECT_EQ(packed.cached_primitives(), PackedMatmul::kMaxCachedPrimitives);
}

TEST(AttentionCore, KeepsABoundedNumberOfShapes) {
  if (!PackedMatmul::available()) GTEST_SKIP() << "built without oneDNN's API (libdnnl-dev)";
  torch::manual_seed(9);
  const auto run = [](int64_t keys) {
    const torch::Tensor q = torch::randn({2, 1, 4}), k = torch::randn({2, keys, 4}), v = torch::randn({2, keys, 4});
    const torch::Tensor expected = torch::matmul(
        torch::softmax(torch::matmul(bfloat16_rounded(q), bfloat16_rounded(k).transpose(1, 2)), -1), bfloat16_rounded(v));
    const torch::Tensor got = attention_core(q, k, v, torch::Tensor(), 1.0);
    EXPECT_LT(((got.to(torch::kDouble) - expected).norm() / expected.norm()).item<double>(), 1e-2) << keys;
  };
  const int64_t shapes = static_cast<int64_t>(kMaxCachedAttentionShapes) + 5;
  for (int64_t keys = 1; keys <= shapes; ++keys) run(keys);
  EXPECT_EQ(cached_attention_shapes(), kMaxCachedAttentionShapes);
  run(1);  // evicted, made again
}

TEST(PackedMatmul, IsNoLongerCurrentOnceItsParametersChangeInPlace) {
  if (!PackedMatmul::available()) GTEST_SKIP() << "built without oneDNN's API (libdnnl-dev)";
  torch::manual_seed(10);
  const torch::Tensor weight = torch::randn({6, 4}), bias = torch::randn({6}), source = torch::randn({4, 6});
  const PackedMatmul plain(weight, bias), derived(source.t().contiguous(), bias, /*made_from=*/source);
  const PackedMatmul view(weight.narrow(0, 0, 3), bias.narrow(0, 0, 3));
  EXPECT_TRUE(plain.is_current() && derived.is_current() && view.is_current());
  torch::NoGradGuard no_grad;
  weight.mul_(2);
  EXPECT_FALSE(plain.is_current());
  EXPECT_FALSE(view.is_current());  // a view shares its base's version counter
  EXPECT_TRUE(derived.is_current());
  source.add_(1);
  EXPECT_FALSE(derived.is_current());
  const PackedMatmul again(weight, bias);
  EXPECT_TRUE(again.is_current());
  bias.zero_();
  EXPECT_FALSE(again.is_current());
}

TEST(AttentionCore, IsTheMaskedSoftmaxOfTheScaledScoresTimesTheValues) {
  if (!PackedMatmul::available()) GTEST_SKIP() << "built without oneDNN's API (libdnnl-dev)";
  torch::manual_seed(6);
  const int64_t n = 4, t = 5, s = 9, d = 16;
  const torch::Tensor q = torch::randn({n, t, d}), k = torch::randn({n, s, d}), v = torch::randn({n, s, d});
  // Keys 6.. hidden in every row, and a causal mask with one bias row per query.
  const torch::Tensor padding = torch::zeros({n, 1, s}).index_put_({torch::indexing::Slice(), 0, torch::indexing::Slice(6)},
                                                                   -std::numeric_limits<float>::infinity());
  const torch::Tensor causal = torch::full({t, s}, -std::numeric_limits<float>::infinity()).triu(1).expand({n, t, s});
  for (const torch::Tensor& bias : {padding, causal, torch::Tensor()}) {
    const torch::Tensor scores = 0.25 * torch::matmul(bfloat16_rounded(q), bfloat16_rounded(k).transpose(1, 2));
    const torch::Tensor expected =
        torch::matmul(torch::softmax(bias.defined() ? scores + bias.to(torch::kDouble) : scores, -1), bfloat16_rounded(v));
    const torch::Tensor got = attention_core(q, k, v, bias, 0.25);
    ASSERT_EQ(got.scalar_type(), torch::kBFloat16);
    // The softmax weights are rounded to bfloat16 before they mix the values.
    EXPECT_LT(((got.to(torch::kDouble) - expected).norm() / expected.norm()).item<double>(), 1e-2);
  }
  // Hidden keys have no influence at all.
  const torch::Tensor other_v = v.clone();
  other_v.narrow(1, 6, s - 6).normal_();
  EXPECT_TRUE(torch::equal(attention_core(q, k, v, padding, 0.25), attention_core(q, k, other_v, padding, 0.25)));
  EXPECT_THROW(attention_core(q, k, v.narrow(1, 0, 8), padding, 0.25), c10::Error);
}

TEST(Linear, UsesItsPackedWeightOnlyForBfloat16ProductsWithoutGradients) {
  torch::manual_seed(4);
  Linear linear(24, 40);
  const torch::Tensor x = torch::randn({2, 5, 24});
  const torch::Tensor float32_before = linear(x);
  const torch::Tensor residual = torch::randn({2, 5, 40});
  linear->prepared = cpu_backend().prepare_product(linear->weight, linear->bias, {});
  // float32 products never use the packed copy; the fused forms are the compositions.
  EXPECT_TRUE(torch::equal(linear(x), float32_before));
  EXPECT_TRUE(torch::equal(linear->forward_through(x, Epilogue::kGelu), torch::gelu(float32_before)));
  EXPECT_TRUE(torch::equal(linear->forward_plus(x, residual), residual + float32_before));
  const PrecisionScope bfloat16(Precision::kBFloat16, kCpu);
  {
    torch::NoGradGuard no_grad;
    const torch::Tensor packed = linear(x);
    const torch::Tensor y = exact_product(x, linear->weight, linear->bias);
    if (PackedMatmul::available()) {
      expect_rounded_exact(packed, y);
      expect_rounded_exact(linear->forward_through(x, Epilogue::kQuickGelu), y * torch::sigmoid(1.702 * y));
      EXPECT_LT((linear->forward_plus(x, residual).to(torch::kDouble) - (y + residual.to(torch::kDouble))).abs().max().item<double>(), 1e-4);
    }
    EXPECT_EQ(packed.scalar_type(), torch::kBFloat16);
    // A weight changed in place after packing (a loaded checkpoint, a training step) is
    // the one multiplied, not the stale packed copy.
    linear->weight.mul_(-1);
    const auto relative_error = [](const torch::Tensor& got, const torch::Tensor& expected) {
      return ((got.to(torch::kDouble) - expected).norm() / expected.norm()).item<double>();
    };
    const torch::Tensor changed = exact_product(x, linear->weight, linear->bias);
    EXPECT_LT(relative_error(linear(x), changed), 1e-2);  // the stale copy would be off by ~1
    EXPECT_LT(relative_error(linear->forward_through(x, Epilogue::kGelu), torch::gelu(changed)), 1e-2);
    linear->weight.mul_(-1);
  }
  // With gradients recorded the product is autocast's, and the weight gets its gradient.
  const torch::Tensor y = linear(x);
  ASSERT_TRUE(y.requires_grad());
  y.to(torch::kFloat).sum().backward();
  ASSERT_TRUE(linear->weight.grad().defined());
  EXPECT_GT(linear->weight.grad().abs().sum().item<double>(), 0.0);
}

}  // namespace
}  // namespace ms::kernels
