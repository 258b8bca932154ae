// bfloat16 autocast (src/model/nn/precision.h): the scopes switch autocast on and off and
// restore it, the float32 islands stay float32, and every model's bfloat16 forward pass
// stays within bfloat16's rounding of its float32 one (and differs from it: the products
// did run in bfloat16).
#include <gtest/gtest.h>
#include <torch/torch.h>

#include "eval/evaluator_model.h"
#include "src/model/transformer/decoding.h"
#include "src/model/inference_weights.h"
#include "src/model/transformer/mask_transformer.h"
#include "src/kernels/kernel_choice.h"
#include "src/model/nn/precision.h"
#include "src/model/transformer/residual_transformer.h"
#include "src/model/vq/tokenizer.h"

namespace ms::model {
namespace {

using namespace ms::kernels;

const c10::Device kCpu(c10::kCPU);

// Within 3 % (relative L2) of the float32 result, and not equal to it: the products ran
// in bfloat16.
void expect_bfloat16_close(const torch::Tensor& bfloat16, const torch::Tensor& float32) {
  const torch::Tensor x = bfloat16.to(torch::kFloat), y = float32.to(torch::kFloat);
  const double error = ((x - y).norm() / y.norm()).item<double>();
  EXPECT_LT(error, 0.03);
  EXPECT_GT(error, 1e-5);
}

// Weights stored in bfloat16 once give what autocast computed: bit for bit, or within
// bfloat16 rounding of it (1 % relative L2) where the CPU products run on packed weights.
void expect_stored_weights_match(const torch::Tensor& stored, const torch::Tensor& autocast) {
  if (!kernel_support().onednn_products) {
    EXPECT_TRUE(torch::equal(stored, autocast));
    return;
  }
  const torch::Tensor x = stored.to(torch::kFloat), y = autocast.to(torch::kFloat);
  EXPECT_LT(((x - y).norm() / y.norm()).item<double>(), 0.01);
}

TEST(Precision, CpuinfoFlagsTellFastBfloat16) {
  EXPECT_TRUE(cpuinfo_has_fast_bfloat16("processor\t: 0\nflags\t\t: fpu avx512f avx512_bf16 avx512_vnni\n"));
  EXPECT_TRUE(cpuinfo_has_fast_bfloat16("flags\t\t: fpu amx_bf16 amx_tile\n"));
  EXPECT_FALSE(cpuinfo_has_fast_bfloat16("flags\t\t: fpu avx512f avx512bw avx512_vnni\n"));
  EXPECT_FALSE(cpuinfo_has_fast_bfloat16("bugs\t\t: avx512_bf16\nflags\t\t: fpu\n"));  // not a flags line
  EXPECT_FALSE(cpuinfo_has_fast_bfloat16("flags\t\t: xavx512_bf16y\n"));               // whole words only
  EXPECT_EQ(usable_precision(Precision::kFloat32, kCpu), Precision::kFloat32);
  EXPECT_EQ(usable_precision(Precision::kBFloat16, kCpu),
            has_fast_bfloat16(kCpu) ? Precision::kBFloat16 : Precision::kFloat32);
}

TEST(Precision, ScopesSwitchAutocastAndRestoreIt) {
  torch::nn::Linear linear(8, 8);
  const torch::Tensor x = torch::randn({2, 8});
  EXPECT_EQ(linear(x).scalar_type(), torch::kFloat);
  {
    const PrecisionScope bfloat16(Precision::kBFloat16, kCpu);
    EXPECT_EQ(linear(x).scalar_type(), torch::kBFloat16);
    {
      const PrecisionScope nested(Precision::kBFloat16, kCpu);
      EXPECT_EQ(linear(x).scalar_type(), torch::kBFloat16);
    }
    EXPECT_EQ(linear(x).scalar_type(), torch::kBFloat16);  // the inner scope's end keeps the outer one
    {
      const Float32Scope island;
      EXPECT_EQ(linear(x).scalar_type(), torch::kFloat);
    }
    EXPECT_EQ(linear(x).scalar_type(), torch::kBFloat16);
    const PrecisionScope float32(Precision::kFloat32, kCpu);  // float32 changes nothing
    EXPECT_EQ(linear(x).scalar_type(), torch::kBFloat16);
  }
  EXPECT_EQ(linear(x).scalar_type(), torch::kFloat);
}

TEST(Precision, CodebookDistancesStayFloat32) {
  // 512 random codes of 512 dimensions: many rows have a runner-up within bfloat16's
  // rounding of the distances (8 bits of mantissa), so bfloat16 distances would change codes.
  ResidualVQ rvq(ResidualVQOptions(/*code_dim=*/512, /*num_quantizers=*/2, /*codebook_size=*/512));
  rvq->eval();
  torch::NoGradGuard no_grad;
  const torch::Tensor latents = torch::randn({4, 64, 512});
  const torch::Tensor float32_codes = rvq->quantize(latents);
  const PrecisionScope bfloat16(Precision::kBFloat16, kCpu);
  EXPECT_TRUE(torch::equal(rvq->quantize(latents), float32_codes));
  EXPECT_TRUE(torch::equal(rvq->forward(latents).indices, float32_codes));
  EXPECT_TRUE(torch::equal(rvq->quantize(latents.to(torch::kBFloat16).to(torch::kFloat)),
                           rvq->quantize(latents.to(torch::kBFloat16))));  // a bfloat16 encoder output is read as float32
}

TokenizerOptions tokenizer_options() {
  TokenizerOptions o;
  o.conv().input_dim(12).width(64).code_dim(64).dropout(0.0);
  o.quantizer().num_quantizers(3).codebook_size(64).quantizer_dropout_prob(0.0);
  return o;
}

TEST(Precision, TokenizerTrainsWithFloat32MasterWeightsAndDecodesCloseToFloat32) {
  Tokenizer tokenizer(tokenizer_options());
  const torch::Tensor features = torch::randn({2, 32, 12});
  tokenizer->train();
  torch::Tensor loss;
  {
    const PrecisionScope bfloat16(Precision::kBFloat16, kCpu);
    const TokenizerOutput out = tokenizer->forward(features);
    EXPECT_EQ(out.reconstruction.scalar_type(), torch::kBFloat16);
    loss = torch::smooth_l1_loss(out.reconstruction, features) + out.quantization.commit_loss;
    EXPECT_EQ(loss.scalar_type(), torch::kFloat);  // losses are float32 islands
  }
  loss.backward();
  for (const auto& p : tokenizer->parameters()) {
    EXPECT_EQ(p.scalar_type(), torch::kFloat);
    if (p.grad().defined()) EXPECT_EQ(p.grad().scalar_type(), torch::kFloat);
  }
  tokenizer->quantizer->update_codebooks();  // a training forward gathered statistics

  tokenizer->eval();
  torch::NoGradGuard no_grad;
  const torch::Tensor codes = tokenizer->tokenize(features);
  const torch::Tensor float32_motion = tokenizer->detokenize(codes);
  DecoderState float32_state, bfloat16_state;
  const torch::Tensor float32_stream = tokenizer->detokenize_stream(codes, float32_state);
  const PrecisionScope bfloat16(Precision::kBFloat16, kCpu);
  const torch::Tensor bfloat16_motion = tokenizer->detokenize(codes);
  // Streaming the same tokens chunk by chunk, the decoder's carried state included.
  const torch::Tensor bfloat16_stream = torch::cat({tokenizer->detokenize_stream(codes.narrow(2, 0, 3), bfloat16_state),
                                                    tokenizer->detokenize_stream(codes.narrow(2, 3, 5), bfloat16_state)},
                                                   1);
  expect_bfloat16_close(bfloat16_motion, float32_motion);
  expect_bfloat16_close(bfloat16_stream, float32_stream);
  store_matmul_weights_for_inference(*tokenizer, Precision::kBFloat16);
  expect_stored_weights_match(tokenizer->detokenize(codes), bfloat16_motion);
  EXPECT_EQ(tokenizer->quantizer->named_buffers()["codebooks"].scalar_type(), torch::kFloat);
}

TEST(Precision, EvaluatorEmbeddingsInBfloat16StayCloseToFloat32) {
  eval::Evaluator evaluator(eval::EvaluatorOptions().vocabulary(20).word_dim(32).movement_width(64).text_hidden(32)
                                .motion_hidden(48).embedding_dim(16));
  evaluator->eval();
  torch::NoGradGuard no_grad;
  const torch::Tensor words = torch::randint(20, {3, 7}), pos = torch::randint(15, {3, 7});
  const torch::Tensor word_lengths = torch::tensor({int64_t{7}, int64_t{5}, int64_t{3}});
  const torch::Tensor motion = torch::randn({3, 40, 263}), frames = torch::tensor({int64_t{40}, int64_t{32}, int64_t{24}});
  const auto embed = [&] {
    return std::pair{evaluator->text_embedding(words, pos, word_lengths), evaluator->motion_embedding(motion, frames)};
  };
  const auto [text_float32, motion_float32] = embed();
  const PrecisionScope bfloat16(Precision::kBFloat16, kCpu);
  const auto [text_bfloat16, motion_bfloat16] = embed();
  expect_bfloat16_close(text_bfloat16, text_float32);
  expect_bfloat16_close(motion_bfloat16, motion_float32);
}

TransformerOptions backbone(ConditionMode mode) {
  return TransformerOptions().width(64).layers(2).heads(4).ffn_width(128).dropout(0.0).condition(mode)
      .compression(2).max_tokens(24).text_width(32).text_pooled_dim(16);
}

TextFeatures random_text(int64_t b) {
  TextFeatures f;
  f.pooled = torch::randn({b, 16});
  f.tokens = torch::randn({b, 6, 32});
  f.padding_mask = torch::arange(6).unsqueeze(0).ge(torch::tensor({int64_t{4}, int64_t{6}}).unsqueeze(1));
  return f;
}

class EveryInjection : public ::testing::TestWithParam<ConditionMode> {};

TEST_P(EveryInjection, TransformerLogitsInBfloat16StayCloseToFloat32) {
  MaskTransformer mask(MaskTransformerOptions().codebook_size(32).backbone(backbone(GetParam())));
  ResidualTransformer residual(ResidualTransformerOptions().codebook_size(32).num_quantizers(3).backbone(backbone(GetParam())));
  mask->eval();
  residual->eval();
  torch::NoGradGuard no_grad;
  const TextFeatures text = random_text(2);
  const torch::Tensor ids = torch::randint(32, {2, 16}, torch::kInt64), memory = torch::tensor({int64_t{0}, int64_t{4}});
  const torch::Tensor codes = torch::randint(32, {2, 3, 16}, torch::kInt64);
  const torch::Tensor layers = torch::tensor({int64_t{1}, int64_t{2}}), padding = torch::zeros({2, 16}, torch::kBool);
  // Decoding's passes predict one layer in every row: the packed projection's case.
  const torch::Tensor one_layer = torch::tensor({int64_t{2}, int64_t{2}});
  const auto logits = [&] {
    const TextContext residual_text = residual->backbone->encode_text(text);
    return std::pair{mask(ids, memory, mask->backbone->encode_text(text)),
                     torch::cat({residual(codes, layers, memory, padding, residual_text),
                                 residual(codes, one_layer, memory, padding, residual_text)})};
  };
  const auto [mask_float32, residual_float32] = logits();
  const PrecisionScope bfloat16(Precision::kBFloat16, kCpu);
  const auto [mask_bfloat16, residual_bfloat16] = logits();
  expect_bfloat16_close(mask_bfloat16, mask_float32);
  expect_bfloat16_close(residual_bfloat16, residual_float32);
  // Guidance and sampling read bfloat16 logits as float32.
  EXPECT_EQ(guided(mask_bfloat16, residual_bfloat16.narrow(0, 0, 2), 2.0).scalar_type(), torch::kFloat);

  // The matrix-product weights stored in bfloat16 once (inference); biases, embeddings and
  // layer norms stay float32.
  store_matmul_weights_for_inference(*mask, Precision::kBFloat16);
  store_matmul_weights_for_inference(*residual, Precision::kBFloat16);
  store_matmul_weights_for_inference(*residual, Precision::kBFloat16);  // idempotent
  const auto [mask_stored, residual_stored] = logits();
  expect_stored_weights_match(mask_stored, mask_bfloat16);
  expect_stored_weights_match(residual_stored, residual_bfloat16);
  const auto parameters = mask->named_parameters();
  for (const char* name : {"head.weight", "backbone.blocks.0.self_attention.in_proj_weight",
                           "backbone.blocks.0.self_attention.out_proj.weight", "backbone.blocks.0.ffn.0.weight"})
    EXPECT_EQ(parameters[name].scalar_type(), torch::kBFloat16) << name;
  for (const char* name :
       {"head.bias", "token_embedding.weight", "backbone.position_embedding.weight", "backbone.final_norm.weight"})
    EXPECT_EQ(parameters[name].scalar_type(), torch::kFloat) << name;
}

INSTANTIATE_TEST_SUITE_P(CrossAttentionInContextAdaLn, EveryInjection,
                         ::testing::Values(ConditionMode::kCrossAttention, ConditionMode::kInContext,
                                           ConditionMode::kAdaLnZero));

}  // namespace
}  // namespace ms::model
