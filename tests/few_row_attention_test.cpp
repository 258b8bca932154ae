// The few-row attention kernels (src/kernels/few_row_attention.h): softmax(scale · q · kᵀ +
// bias) · v per (batch row, head), read through the strides of a packed projection and
// written with the heads merged, against the float64 attention of the bfloat16 operands;
// and MultiheadAttention's inference path on them against its float32 path.
#include "src/kernels/few_row_attention.h"

#include <gtest/gtest.h>
#include <torch/torch.h>

#include <cmath>
#include <limits>

#include "src/model/inference_weights.h"
#include "src/model/nn/attention.h"
#include "src/kernels/few_row_matmul.h"
#include "src/model/nn/precision.h"
#include "tests/bfloat16_products.h"
#include "tests/test_support.h"

namespace ms::kernels {
namespace {

using namespace ms::model;

HeadRows rows_of(const torch::Tensor& x) {  // (B, H, rows, D) bfloat16 view
  return {reinterpret_cast<const uint16_t*>(x.data_ptr()), x.stride(0), x.stride(1), x.stride(2)};
}

// (B, T, H · D) bfloat16 from the kernels; `bias` broadcastable to (B, H, T, S) float32.
torch::Tensor run_kernels(const torch::Tensor& q, const torch::Tensor& k, const torch::Tensor& v, const torch::Tensor& bias,
                          double scale) {
  const FewRowAttentionShape shape{q.size(0), q.size(1), q.size(2), k.size(2), q.size(3)};
  torch::Tensor bias4;
  HeadBias head_bias{};
  if (bias.defined()) {
    bias4 = bias.expand({shape.batch, shape.heads, shape.queries, shape.keys});
    head_bias = {bias4.data_ptr<float>(), bias4.stride(0), bias4.stride(1), bias4.stride(2)};
  }
  // NaN bits: every value must be written.
  torch::Tensor out = torch::full({shape.batch, shape.queries, shape.heads * shape.width},
                                  std::numeric_limits<float>::quiet_NaN(), torch::kBFloat16);
  few_row_attention(shape, rows_of(q), rows_of(k), rows_of(v), bias.defined() ? &head_bias : nullptr,
                    static_cast<float>(scale), reinterpret_cast<uint16_t*>(out.data_ptr()));
  return out;
}

// The same attention in float64 on the bfloat16 values, heads merged.
torch::Tensor exact_attention(const torch::Tensor& q, const torch::Tensor& k, const torch::Tensor& v, const torch::Tensor& bias,
                              double scale) {
  torch::Tensor scores = torch::matmul(q.to(torch::kDouble), k.to(torch::kDouble).transpose(2, 3)) * scale;
  if (bias.defined()) scores = scores + bias.to(torch::kDouble);
  const torch::Tensor y = torch::matmul(torch::softmax(scores, -1), v.to(torch::kDouble));  // (B, H, T, D)
  return y.transpose(1, 2).reshape({q.size(0), q.size(2), q.size(1) * q.size(3)});
}

// q, k and v as self-attention leaves them: views of one (B, T, 3 · H · D) projection.
struct Projection {
  torch::Tensor packed, q, k, v;
};

Projection self_projection(int64_t b, int64_t t, int64_t heads, int64_t width) {
  Projection p;
  p.packed = torch::randn({b, t, 3 * heads * width}).to(torch::kBFloat16);
  const torch::Tensor parts = p.packed.view({b, t, 3, heads, width}).permute({2, 0, 3, 1, 4});
  p.q = parts[0], p.k = parts[1], p.v = parts[2];
  return p;
}

TEST(FewRowAttention, IsTheSoftmaxOfTheScaledScoresTimesTheValuesForEveryTileAndKeyRemainder) {
  if (!FewRowMatmul::supported()) GTEST_SKIP() << "this CPU has no AVX-512 BF16";
  torch::manual_seed(21);
  // Self-attention in place in the projection, causal: every score-tile height (8) and
  // weighted-sum tile height (6) remainder, keys within and past one register of 16.
  for (const int64_t width : {16, 64, 80})
    for (const int64_t t : {1, 5, 8, 9, 12, 17, 23, 33}) {
      SCOPED_TRACE("self-attention, width " + std::to_string(width) + ", " + std::to_string(t) + " tokens");
      const Projection p = self_projection(2, t, 3, width);
      const torch::Tensor causal = causal_bias(t, torch::kFloat);
      const double scale = 1 / std::sqrt(static_cast<double>(width));
      test::expect_rounded_exact(run_kernels(p.q, p.k, p.v, causal, scale), exact_attention(p.q, p.k, p.v, causal, scale));
      test::expect_rounded_exact(run_kernels(p.q, p.k, p.v, {}, scale), exact_attention(p.q, p.k, p.v, {}, scale));
    }
  // Cross-attention on contiguous keys and values (a cached context), padded keys hidden.
  for (const int64_t s : {1, 6, 9, 16, 17, 40}) {
    SCOPED_TRACE("cross-attention, " + std::to_string(s) + " keys");
    const torch::Tensor q = torch::randn({2, 4, 12, 64}).to(torch::kBFloat16);
    const torch::Tensor k = torch::randn({2, 4, s, 64}).to(torch::kBFloat16), v = torch::randn({2, 4, s, 64}).to(torch::kBFloat16);
    torch::Tensor padding = torch::zeros({2, s}, torch::kBool);
    if (s > 1) padding.index_put_({1, s - 1}, true);
    const torch::Tensor bias = padding_bias(padding, torch::kFloat);  // (B, 1, 1, S)
    test::expect_rounded_exact(run_kernels(q, k, v, bias, 0.125), exact_attention(q, k, v, bias, 0.125));
  }
}

TEST(FewRowAttention, IgnoresMaskedKeysGivesNaNWhereEveryKeyIsMaskedAndSplitsExactlyOverThreads) {
  if (!FewRowMatmul::supported()) GTEST_SKIP() << "this CPU has no AVX-512 BF16";
  torch::manual_seed(22);
  const Projection p = self_projection(2, 23, 6, 64);
  torch::Tensor bias = causal_bias(23, torch::kFloat).expand({2, 6, 23, 23}).contiguous();
  bias[1][2][4].fill_(-std::numeric_limits<float>::infinity());  // one query row sees no key
  const torch::Tensor out = run_kernels(p.q, p.k, p.v, bias, 0.125);
  const torch::Tensor hidden_row = out[1][4].narrow(0, 2 * 64, 64);
  EXPECT_TRUE(hidden_row.isnan().all().item<bool>());
  EXPECT_EQ(out.isnan().sum().item<int64_t>(), 64) << "only that head's row is NaN";
  // The values of keys a query does not see do not reach it: the last key is seen by the last
  // query only.
  torch::Tensor other = p.packed.clone();
  other.view({2, 23, 3, 6, 64}).select(2, 2).select(1, 22).fill_(1000);
  const torch::Tensor other_v = other.view({2, 23, 3, 6, 64}).permute({2, 0, 3, 1, 4})[2];
  const torch::Tensor changed = run_kernels(p.q, p.k, other_v, bias, 0.125);
  EXPECT_TRUE(torch::equal(changed.narrow(1, 0, 22).nan_to_num(), out.narrow(1, 0, 22).nan_to_num()));
  EXPECT_FALSE(torch::equal(changed.narrow(1, 22, 1), out.narrow(1, 22, 1)));

  const auto [one_thread, two_threads] =
      test::on_one_then_two_threads([&] { return run_kernels(p.q, p.k, p.v, bias, 0.125); });
  EXPECT_TRUE(torch::equal(one_thread.nan_to_num(), two_threads.nan_to_num()));
  EXPECT_TRUE(torch::equal(one_thread.nan_to_num(), out.nan_to_num()));
}

TEST(FewRowAttention, RefusesHeadWidthsOffSixteenAndNoKeys) {
  const bool here = FewRowMatmul::supported();
  EXPECT_EQ(few_row_attention_takes({1, 2, 3, 4, 64}), here);
  EXPECT_FALSE(few_row_attention_takes({1, 2, 3, 4, 24}));
  EXPECT_FALSE(few_row_attention_takes({1, 2, 3, 0, 64}));
  uint16_t out = 0;
  EXPECT_THROW(few_row_attention({1, 1, 1, 1, 24}, HeadRows{}, HeadRows{}, HeadRows{}, nullptr, 1, &out), std::invalid_argument);
}

// Inference in bfloat16 on packed weights (the kernels where the CPU has them) is the
// float32 module within bfloat16's precision, for self- and cross-attention, cached or not.
TEST(FewRowAttention, GivesMultiheadAttentionsInferenceItsFloat32Output) {
  if (!PackedMatmul::available()) GTEST_SKIP() << "this build has no oneDNN: no packed inference path";
  torch::manual_seed(23);
  MultiheadAttention attention(AttentionOptions(128, 2));
  torch::NoGradGuard no_grad;
  const torch::Tensor x = torch::randn({2, 12, 128}), context = torch::randn({2, 9, 128});
  const torch::Tensor causal = causal_bias(12, torch::kFloat);
  torch::Tensor padding = torch::zeros({2, 9}, torch::kBool);
  padding.index_put_({0, 8}, true);
  const torch::Tensor hidden = padding_bias(padding, torch::kFloat);
  const torch::Tensor self_float32 = attention(x, x, causal), cross_float32 = attention(x, context, hidden);
  model::store_matmul_weights_for_inference(*attention, Precision::kBFloat16);
  const PrecisionScope bfloat16(Precision::kBFloat16, torch::kCPU);
  const auto relative_error = [](const torch::Tensor& got, const torch::Tensor& expected) {
    return ((got.to(torch::kFloat) - expected).norm() / expected.norm()).item<double>();
  };
  EXPECT_LT(relative_error(attention(x, x, causal), self_float32), 0.02);
  EXPECT_LT(relative_error(attention(x, context, hidden), cross_float32), 0.02);
  const KeyValue cached = attention->project_key_value(context);
  EXPECT_TRUE(torch::equal(attention->attend(x, cached, hidden), attention(x, context, hidden)));
}

}  // namespace
}  // namespace ms::kernels
