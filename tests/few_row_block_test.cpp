// A transformer block's inference pass on the few-row kernels (src/kernels/few_row_block.h):
// the bits of the block's tensor path, which runs the same kernels operator by operator,
// for the mask and residual transformers' blocks and CLIP's; within bfloat16's precision
// of the float32 block; and left to the tensor path where gradients are recorded or there
// are more rows than the kernels take.
#include "src/kernels/few_row_block.h"

#include <gtest/gtest.h>
#include <torch/torch.h>

#include "src/model/transformer/conditioned_transformer.h"
#include "src/kernels/few_row_matmul.h"
#include "src/model/inference_weights.h"
#include "src/model/nn/precision.h"
#include "src/text/text_transformer.h"

namespace ms::kernels {
namespace {

using namespace ms::model;

double relative_error(const torch::Tensor& got, const torch::Tensor& expected) {
  return ((got.to(torch::kFloat) - expected).norm() / expected.norm()).item<double>();
}

TEST(FewRowBlock, GivesTheTransformerBlocksTensorPathBitForBit) {
  if (!FewRowMatmul::supported() || !PackedMatmul::available()) GTEST_SKIP() << "no few-row kernels here";
  const auto make_block = [] {
    torch::manual_seed(31);  // the same weights each time
    TransformerBlock block(TransformerOptions().width(128).heads(2).ffn_width(256));
    block->eval();
    return block;
  };
  TransformerBlock block = make_block(), float32_block = make_block();
  torch::NoGradGuard no_grad;
  const torch::Tensor x = torch::randn({2, 12, 128}), context = torch::randn({2, 9, 128});
  const torch::Tensor causal = causal_bias(12, torch::kFloat);
  torch::Tensor padding = torch::zeros({2, 9}, torch::kBool);
  padding.index_put_({1, 8}, true);
  const KeyValue float32_cross = float32_block->cross_attention->project_key_value(context);
  const torch::Tensor expected_float32 =
      float32_block->forward(x, causal, &float32_cross, padding_bias(padding, torch::kFloat), {});

  store_matmul_weights_for_inference(*block, Precision::kBFloat16);
  const PrecisionScope bfloat16(Precision::kBFloat16, torch::kCPU);
  const KeyValue cross = block->cross_attention->project_key_value(context);
  const torch::Tensor hidden = padding_bias(padding, cross.keys.scalar_type());
  ASSERT_TRUE(block->prepared_block) << "prepared by the kernel backend";
  const FewRowBlock& kernels = dynamic_cast<const FewRowBlock&>(*block->prepared_block);
  const torch::Tensor got = kernels.run(x, causal, &cross, hidden);
  ASSERT_TRUE(got.defined()) << "24 rows of 128 on packed weights: the kernels take it";

  // The tensor path, operator by operator.
  torch::Tensor y = block->self_attention->forward(block->norm_self->forward_for_products(x),
                                                   block->norm_self->forward_for_products(x), causal, x);
  y = block->cross_attention->attend(block->norm_cross->forward_for_products(y), cross, hidden, y);
  const torch::Tensor up = block->ffn[0]->as<Linear>()->forward_through(block->norm_ffn->forward_for_products(y), Epilogue::kGelu);
  const torch::Tensor expected = block->ffn[3]->as<Linear>()->forward_plus(up, y);
  EXPECT_TRUE(torch::equal(got, expected));
  EXPECT_TRUE(torch::equal(block->forward(x, causal, &cross, hidden, {}), got)) << "forward() takes the kernels";
  EXPECT_LT(relative_error(got, expected_float32), 0.02);

  // Not for more rows than the kernels take, nor where gradients are recorded.
  const torch::Tensor many = torch::randn({3, 22, 128});  // 66 rows
  const KeyValue cross3 = block->cross_attention->project_key_value(torch::randn({3, 9, 128}));
  EXPECT_FALSE(kernels.run(many, causal_bias(22, torch::kFloat), &cross3, {}).defined());
  torch::GradMode::set_enabled(true);
  EXPECT_FALSE(kernels.run(x.clone().requires_grad_(), causal, &cross, hidden).defined());
  torch::GradMode::set_enabled(false);
}

TEST(FewRowBlock, GivesClipsBlockItsTensorPathBitForBit) {
  if (!FewRowMatmul::supported() || !PackedMatmul::available()) GTEST_SKIP() << "no few-row kernels here";
  torch::manual_seed(32);
  text::ResidualAttentionBlock block(64, 4);
  torch::NoGradGuard no_grad;
  const torch::Tensor x = torch::randn({1, 9, 64}), causal = causal_bias(9, torch::kFloat);
  store_matmul_weights_for_inference(*block, Precision::kBFloat16);
  const PrecisionScope bfloat16(Precision::kBFloat16, torch::kCPU);
  ASSERT_TRUE(block->prepared_block) << "prepared by the kernel backend";
  const torch::Tensor got = block->prepared_block->run(x, causal, nullptr, {});
  ASSERT_TRUE(got.defined());
  const torch::Tensor h = block->ln_1->forward_for_products(x);
  const torch::Tensor y = block->attn(h, h, causal, x);
  EXPECT_TRUE(torch::equal(got, block->mlp(block->ln_2->forward_for_products(y), y)));
  EXPECT_TRUE(torch::equal(block->forward(x, causal), got));
}

}  // namespace
}  // namespace ms::kernels
