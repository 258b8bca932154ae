// Mask and residual transformers, the length estimator and their decoding: shapes for
// every injection mode and compression, masking statistics, guidance, memory tokens,
// weight sharing and serialisation.
#include <gtest/gtest.h>
#include <torch/torch.h>

#include <cmath>
#include <tuple>

#include "src/model/transformer/decoding.h"
#include "src/model/inference_weights.h"
#include "src/model/transformer/length_estimator.h"
#include "src/model/transformer/mask_transformer.h"
#include "src/model/nn/precision.h"
#include "src/model/transformer/residual_transformer.h"
#include "src/text/text_transformer.h"
#include "tests/test_support.h"
#include "train/token_dataset.h"

namespace ms::model {
namespace {

constexpr int64_t kCodes = 16;

TransformerOptions backbone(ConditionMode mode, int64_t compression) {
  return TransformerOptions().width(32).layers(2).heads(4).ffn_width(48).dropout(0.0).condition(mode)
      .compression(compression).max_tokens(24).text_width(20).text_pooled_dim(12);
}

text::TextFeatures random_text(int64_t b, int64_t s = 5) {
  text::TextFeatures f;
  f.pooled = torch::randn({b, 12});
  f.tokens = torch::randn({b, s, 20});
  f.padding_mask = torch::arange(s).unsqueeze(0).ge(torch::arange(2, 2 + b).clamp_max(s).unsqueeze(1));
  return f;
}

double max_abs_diff(const torch::Tensor& a, const torch::Tensor& b) { return (a - b).abs().max().item<double>(); }

class Modes : public ::testing::TestWithParam<std::tuple<ConditionMode, int64_t>> {};

TEST_P(Modes, MaskAndResidualTransformersPredictEveryToken) {
  const auto [mode, r] = GetParam();
  MaskTransformer mask(MaskTransformerOptions().codebook_size(kCodes).backbone(backbone(mode, r)));
  ResidualTransformer residual(ResidualTransformerOptions().codebook_size(kCodes).num_quantizers(3).backbone(backbone(mode, r)));
  torch::NoGradGuard no_grad;
  const torch::Tensor ids = torch::randint(kCodes, {3, 16}, torch::kInt64);
  const torch::Tensor memory = torch::tensor({int64_t{0}, r, 2 * r});
  const TextContext text = mask->backbone->encode_text(random_text(3));
  EXPECT_EQ(mask(ids, memory, text).sizes(), (std::vector<int64_t>{3, 16, kCodes}));
  const torch::Tensor codes = torch::randint(kCodes, {3, 3, 16}, torch::kInt64);
  const TextContext rtext = residual->backbone->encode_text(random_text(3), torch::tensor({false, true, false}));
  const torch::Tensor padding = torch::zeros({3, 16}, torch::kBool);
  EXPECT_EQ(residual(codes, torch::tensor({1, 2, 1}, torch::kInt64), memory, padding, rtext).sizes(),
            (std::vector<int64_t>{3, 16, kCodes}));
}

INSTANTIATE_TEST_SUITE_P(AllInjectionsAndCompressions, Modes,
                         ::testing::Combine(::testing::Values(ConditionMode::kCrossAttention, ConditionMode::kInContext,
                                                              ConditionMode::kAdaLnZero),
                                            ::testing::Values(1, 2, 4)));

TEST(ConditionedTransformer, CompressionStillResolvesEveryPosition) {
  // With R = 2, the two tokens merged into one position get different outputs, and each
  // output reacts to its own token: expand(merge(.)) keeps per-token information.
  MaskTransformer mask(MaskTransformerOptions().codebook_size(kCodes).backbone(backbone(ConditionMode::kCrossAttention, 2)));
  mask->eval();
  torch::NoGradGuard no_grad;
  const TextContext text = mask->backbone->encode_text(random_text(1));
  const torch::Tensor ids = torch::randint(kCodes, {1, 8}, torch::kInt64);
  const torch::Tensor logits = mask(ids, torch::zeros({1}, torch::kInt64), text);
  for (int64_t i = 0; i < 8; i += 2) EXPECT_GT(max_abs_diff(logits[0][i], logits[0][i + 1]), 1e-4);
  torch::Tensor changed = ids.clone();
  changed[0][5] = (ids[0][5].item<int64_t>() + 1) % kCodes;
  const torch::Tensor after = mask(changed, torch::zeros({1}, torch::kInt64), text);
  EXPECT_GT(max_abs_diff(after[0][5], logits[0][5]), 1e-4);
  EXPECT_GT(max_abs_diff(after[0][4], logits[0][4]), 1e-4);  // its partner in the merged position
}

TEST(ConditionedTransformer, AdaLnZeroStartsAsTheIdentityOfTheText) {
  MaskTransformer mask(MaskTransformerOptions().codebook_size(kCodes).backbone(backbone(ConditionMode::kAdaLnZero, 1)));
  torch::NoGradGuard no_grad;
  const torch::Tensor ids = torch::randint(kCodes, {2, 6}, torch::kInt64);
  const torch::Tensor a = mask(ids, torch::zeros({2}, torch::kInt64), mask->backbone->encode_text(random_text(2)));
  const torch::Tensor b = mask(ids, torch::zeros({2}, torch::kInt64), mask->backbone->encode_text(random_text(2)));
  EXPECT_LT(max_abs_diff(a, b), 1e-6);  // zero-initialised modulation: text has no effect yet
}

// The paper's rule (§3.2): of the target positions, round(cos(π u / 2) · n) are chosen, n
// the row's own target count; of those 80 % become [MASK], 10 % a random code and 10 %
// stay. MoMask's transformer.py corrupts otherwise, and is not copied: it counts the
// chosen positions over the padded length (then drops the padding), and draws its random
// codes first (10 %) and [MASK] for 88 % of the rest, so 79.2 % [MASK], 10 % random and
// 10.8 % kept. Rows here have 36 or 18 target positions (18 of padding) to tell the two apart.
TEST(Decoding, TrainingCorruptionFollowsTheCosineScheduleAnd801010) {
  torch::manual_seed(7);
  const int64_t b = 4000, length = 40;
  const torch::Tensor ids = torch::randint(1000, {b, length}, torch::kInt64);
  torch::Tensor target = torch::ones({b, length}, torch::kBool);
  target.narrow(1, 0, 4).fill_(false);  // 4 memory tokens: never chosen
  target.slice(0, 1, b, 2).narrow(1, 22, 18).fill_(false);  // odd rows: the last 18 are padding
  const MaskedTokens m = corrupt_for_training(ids, target, 1000, 1000);
  EXPECT_EQ(m.loss_mask.narrow(1, 0, 4).sum().item<int64_t>(), 0);
  EXPECT_EQ(m.loss_mask.logical_and(target.logical_not()).sum().item<int64_t>(), 0);  // nor padding
  EXPECT_TRUE(m.input.narrow(1, 0, 4).equal(ids.narrow(1, 0, 4)));
  EXPECT_GE(m.loss_mask.sum(1).min().item<int64_t>(), 1);
  // E[round(cos(pi u / 2) * n)] / n ~= 2 / pi = 0.6366 for each row's own n (rounding
  // changes it by < 0.02 at n = 18); over the padded length 40 the short rows would have 0.36.
  const torch::Tensor chosen = m.loss_mask.to(torch::kFloat).sum(1);
  EXPECT_NEAR(chosen.slice(0, 0, b, 2).mean().item<double>() / 36.0, 2.0 / M_PI, 0.01);
  EXPECT_NEAR(chosen.slice(0, 1, b, 2).mean().item<double>() / 18.0, 2.0 / M_PI, 0.02);
  const torch::Tensor chosen_input = m.input.index({m.loss_mask}), chosen_ids = ids.index({m.loss_mask});
  const double n = static_cast<double>(chosen_input.numel());
  const double masked = chosen_input.eq(1000).sum().item<double>() / n;
  const double kept = chosen_input.eq(chosen_ids).sum().item<double>() / n;
  // About 69,000 chosen positions: the shares' standard errors are 0.0015 (80 %) and
  // 0.0011 (10 %), so the bounds tell ours from MoMask's split.
  EXPECT_NEAR(masked, 0.8, 0.005);                  // MoMask's: 0.792
  EXPECT_NEAR(kept, 0.1 + 0.1 / 1000, 0.005);       // a random code equals the original 1 time in 1000
  EXPECT_NEAR(1.0 - masked - kept, 0.1, 0.005);
}

TEST(Decoding, GuidanceAtScaleOneIsTheConditionalLogits) {
  const torch::Tensor cond = torch::randn({2, 5, 7}), uncond = torch::randn({2, 5, 7});
  EXPECT_TRUE(guided(cond, uncond, 1.0).equal(cond));
  EXPECT_LT(max_abs_diff(guided(cond, uncond, 4.0), uncond + 4.0 * (cond - uncond)), 1e-6);
}

TEST(Decoding, TopKSamplingOnlyDrawsKeptCodes) {
  const torch::Tensor logits = torch::randn({64, 3, 20});
  const torch::Tensor top2 = std::get<1>(logits.topk(2, -1));
  for (bool gumbel : {true, false}) {
    const torch::Tensor codes = sample_codes(logits, {1.0, 0.1, gumbel});  // ceil(0.1 * 20) = 2 kept
    EXPECT_TRUE(codes.unsqueeze(-1).eq(top2).any(-1).all().item<bool>());
  }
  EXPECT_TRUE(sample_codes(logits, {1e-12, 0.0, true}).equal(logits.argmax(-1)));  // temperature -> 0: greedy
}

TEST(Decoding, TopKSamplingKeepsTheLargestKOfAThousandCodesAndExactlyKAmongTies) {
  // The decoders' size: 1,024 codes, the top 10 % (103) kept; a very high temperature
  // draws almost uniformly among the kept ones.
  torch::manual_seed(12);
  const torch::Tensor rows = torch::randn({1, 24, 1024}).to(torch::kBFloat16).to(torch::kFloat);  // ties too
  const torch::Tensor top = std::get<0>(rows.topk(103, -1)).select(-1, 102).unsqueeze(-1);  // the 103rd largest
  for (bool gumbel : {true, false}) {
    const torch::Tensor codes = sample_codes(rows.expand({300, 24, 1024}).contiguous(), {1e6, 0.1, gumbel});
    const torch::Tensor drawn = rows.expand({300, 24, 1024}).gather(-1, codes.unsqueeze(-1)).squeeze(-1);
    EXPECT_TRUE(drawn.ge(top.squeeze(-1)).all().item<bool>()) << (gumbel ? "Gumbel" : "multinomial");
    // 300 draws among 103 equally likely codes reach about 97 of them.
    for (int64_t r = 0; r < 24; ++r)
      EXPECT_GT(std::get<0>(at::_unique(codes.select(1, r))).numel(), 85) << r;
  }
  // Four codes tie at the largest value and k = 3: three of them are kept, never a fourth.
  const torch::Tensor tied = torch::tensor({3.0f, 1.0f, 3.0f, 3.0f, 0.0f, 3.0f}).view({1, 1, 6}).expand({3000, 1, 6});
  const torch::Tensor codes = sample_codes(tied.contiguous(), {1e6, 0.5, true});
  EXPECT_TRUE(codes.ne(1).logical_and(codes.ne(4)).all().item<bool>());
  EXPECT_EQ(std::get<0>(at::_unique(codes)).numel(), 3);
}

TEST(Decoding, TopKSamplingDrawsEachKeptCodeWithItsSoftmaxProbability) {
  // 6 codes, the top half kept: codes 4, 1 and 2 with probabilities softmax(2, 1, 0.5).
  const torch::Tensor row = torch::tensor({-1.0f, 1.0f, 0.5f, -3.0f, 2.0f, 0.0f});
  const torch::Tensor logits = row.view({1, 1, 6}).expand({20000, 1, 6});
  const torch::Tensor kept = torch::tensor({2.0f, 1.0f, 0.5f}).softmax(0);
  for (bool gumbel : {true, false}) {
    const torch::Tensor codes = sample_codes(logits, {1.0, 0.5, gumbel});
    const std::vector<int64_t> code = {4, 1, 2};
    for (size_t i = 0; i < code.size(); ++i)
      EXPECT_NEAR(codes.eq(code[i]).to(torch::kDouble).mean().item<double>(), kept[i].item<double>(), 0.015)
          << "code " << code[i] << (gumbel ? " (Gumbel)" : " (multinomial)");
  }
}

TEST(Decoding, RemaskingTakesTheLowestScoredTargetsOfEachRow) {
  // Row 0: the two lowest are 4 and 1, of which 1 is a target; row 1: three asked, the
  // tie at 0.5 broken towards the first.
  const torch::Tensor scores = torch::tensor({{0.9f, 0.1f, 0.7f, 0.2f, 0.0f}, {0.5f, 0.3f, 0.5f, 0.8f, 0.5f}});
  const torch::Tensor target = torch::tensor({{true, true, true, true, false}, {true, true, true, true, true}});
  const torch::Tensor count = torch::tensor({{2.0f}, {3.0f}});
  const torch::Tensor expected = torch::tensor({{false, true, false, false, false}, {true, true, true, false, false}});
  EXPECT_TRUE(lowest_scored(scores, count, target).equal(expected));
  // Distinct random scores: the same positions as ranking the whole row.
  torch::manual_seed(5);
  const torch::Tensor random = torch::rand({6, 24});
  const torch::Tensor counts = torch::randint(1, 24, {6, 1}).to(torch::kFloat);
  const torch::Tensor targets = torch::rand({6, 24}).lt(0.8);
  const torch::Tensor ranked = random.argsort(1, false).argsort(1, false).lt(counts) & targets;
  EXPECT_TRUE(lowest_scored(random, counts, targets).equal(ranked));
}

TEST(Decoding, AGuidedDrawIsGuidanceSamplingAndTheSoftmaxOfTheDrawnCode) {
  // What decode_base_layer and decode_residual_layers do each step, composed from the
  // tensor operators, against draw_guided_codes (which fuses them on CPU rows where it
  // can) from the same generator state: the same codes, the same probabilities.
  torch::manual_seed(3);
  const int64_t b = 2, length = 24, codes = 1024;
  const torch::Tensor needed = torch::rand({b, length}).lt(0.6);
  const torch::Tensor current = torch::randint(codes, {b, length}, torch::kInt64);
  for (const auto type : {torch::kFloat, torch::kBFloat16})
    for (const double scale : {1.0, 4.0})
      for (const double fraction : {0.1, 0.0}) {
        const SamplingOptions sampling{0.8, fraction, true};
        const torch::Tensor both = (3 * torch::randn({2 * b, length, codes})).to(type);
        torch::manual_seed(41);
        const GuidedDraw draw = draw_guided_codes(both, scale, sampling, needed, current, true);
        torch::manual_seed(41);
        const torch::Tensor logits = guided(both.narrow(0, 0, b), both.narrow(0, b, b), scale);
        const torch::Tensor drawn = sample_codes(logits, sampling);
        const torch::Tensor p = torch::softmax(logits, -1).gather(-1, drawn.unsqueeze(-1)).squeeze(-1);
        const std::string where = std::string(type == torch::kFloat ? "float32" : "bfloat16") + " scale " +
                                  std::to_string(scale) + " top-k " + std::to_string(fraction);
        EXPECT_TRUE(draw.codes.equal(torch::where(needed, drawn, current))) << where;
        EXPECT_LT(max_abs_diff(draw.confidence, p.masked_fill(~needed, 0.0)), 1e-6 * p.max().item<double>()) << where;
        EXPECT_GT(p.masked_select(needed).min().item<double>(), 0.0) << where;
        EXPECT_EQ(draw.codes.scalar_type(), torch::kInt64);
        torch::manual_seed(41);
        EXPECT_TRUE(draw_guided_codes(both, scale, sampling, needed, current, false).codes.equal(draw.codes)) << where;
      }
  // Logits without their unconditional half are refused, not read past.
  const torch::Tensor half = torch::randn({b, length, codes});
  EXPECT_THROW(draw_guided_codes(half, 4.0, SamplingOptions{}, needed, current, true), c10::Error);
}

TEST(Decoding, MemoryTokensAreNeverChangedAndDecodingIsDeterministic) {
  MaskTransformer mask(MaskTransformerOptions().codebook_size(kCodes).backbone(backbone(ConditionMode::kCrossAttention, 2)));
  ResidualTransformer residual(ResidualTransformerOptions().codebook_size(kCodes).num_quantizers(3).backbone(backbone(ConditionMode::kCrossAttention, 2)));
  mask->eval();
  residual->eval();
  torch::NoGradGuard no_grad;
  const text::TextFeatures text = random_text(2);
  const torch::Tensor memory = torch::randint(kCodes, {2, 4}, torch::kInt64);
  const torch::Tensor lengths = torch::tensor({7, 10}, torch::kInt64);
  const auto decode = [&](int64_t seed, int64_t iterations) {
    torch::manual_seed(seed);
    GenerationOptions options;
    options.iterations = iterations;
    return decode_base_layer(mask, guidance_context(mask->backbone, text), memory, lengths, options);
  };
  const torch::Tensor ids = decode(7, 10);
  EXPECT_EQ(ids.sizes(), (std::vector<int64_t>{2, 14}));
  EXPECT_TRUE(ids.narrow(1, 0, 4).equal(memory));
  EXPECT_TRUE(ids.lt(kCodes).narrow(1, 4, 7).all().item<bool>());           // no [MASK] left
  EXPECT_TRUE(ids[0].narrow(0, 11, 3).eq(mask->options.pad_id()).all().item<bool>());  // padding stays
  EXPECT_TRUE(decode(7, 10).equal(ids));
  // One iteration masks and fills every target at once (MoMask's schedule at M = 1).
  const torch::Tensor once = decode(7, 1);
  EXPECT_TRUE(once.narrow(1, 0, 4).equal(memory));
  EXPECT_TRUE(once[0].narrow(0, 4, 7).lt(kCodes).all().item<bool>());
  EXPECT_TRUE(once[1].narrow(0, 4, 10).lt(kCodes).all().item<bool>());

  torch::Tensor codes = torch::randint(kCodes, {2, 3, 14}, torch::kInt64);
  const TokenLayout layout =
      TokenLayout::of(torch::full({2}, 4, torch::kInt64), lengths, residual->options.backbone().compression());
  ASSERT_EQ(layout.length(), 14);
  const torch::Tensor before = codes.clone();
  codes = decode_residual_layers(residual, guidance_context(residual->backbone, text), codes, layout, GenerationOptions{});
  EXPECT_TRUE(codes.narrow(2, 0, 4).equal(before.narrow(2, 0, 4)));  // memory: every layer kept
  EXPECT_TRUE(codes.select(1, 0).equal(before.select(1, 0)));        // layer 0 is the input
}

// With two threads the conditional and the unconditional half of each guided pass run
// on a thread each; the codes must be those of the batched passes on one thread, in
// float32 and in bfloat16 on the packed inference kernels that streaming uses.
TEST(Decoding, TwoThreadsDecodeTheCodesOfOne) {
  MaskTransformer mask(MaskTransformerOptions().codebook_size(kCodes).backbone(backbone(ConditionMode::kCrossAttention, 2)));
  ResidualTransformer residual(ResidualTransformerOptions().codebook_size(kCodes).num_quantizers(3).backbone(backbone(ConditionMode::kCrossAttention, 2)));
  mask->eval();
  residual->eval();
  const text::TextFeatures text = random_text(2);
  const torch::Tensor memory = torch::randint(kCodes, {2, 3, 4}, torch::kInt64);
  const torch::Tensor lengths = torch::tensor({7, 10}, torch::kInt64);
  const TokenLayout layout =
      TokenLayout::of(torch::full({2}, 4, torch::kInt64), lengths, residual->options.backbone().compression());
  const auto decode = [&](Precision precision) {
    torch::InferenceMode inference;
    const PrecisionScope scope(precision, c10::Device(c10::kCPU));
    torch::manual_seed(5);
    torch::Tensor codes = torch::zeros({2, 3, 14}, torch::kInt64);
    codes.narrow(2, 0, 4).copy_(memory);
    codes.select(1, 0).copy_(
        decode_base_layer(mask, guidance_context(mask->backbone, text), memory.select(1, 0), lengths, GenerationOptions{}));
    return decode_residual_layers(residual, guidance_context(residual->backbone, text), codes, layout,
                                  GenerationOptions{});
  };
  const auto [float32, float32_two] = test::on_one_then_two_threads([&] { return decode(Precision::kFloat32); });
  EXPECT_TRUE(float32_two.equal(float32));
  store_matmul_weights_for_inference(*mask, Precision::kBFloat16);
  store_matmul_weights_for_inference(*residual, Precision::kBFloat16);
  const auto [bfloat16, bfloat16_two] = test::on_one_then_two_threads([&] { return decode(Precision::kBFloat16); },
                                                                      test::TwoThreads::kOnARunningKernelTeam);
  EXPECT_TRUE(bfloat16_two.equal(bfloat16));
  // Every layer drawn at every target position: no [MASK] left.
  EXPECT_TRUE(float32.masked_select(layout.target.unsqueeze(1).expand_as(float32)).lt(kCodes).all().item<bool>());
}

TEST(ResidualTransformer, OutputProjectionIsTheInputEmbeddingTensor) {
  ResidualTransformer residual(ResidualTransformerOptions().codebook_size(kCodes).num_quantizers(4).backbone(backbone(ConditionMode::kCrossAttention, 1)));
  for (int64_t k = 0; k < 4; ++k) {
    EXPECT_EQ(residual->input_embedding(k).data_ptr(), residual->output_projection(k).data_ptr());
    EXPECT_TRUE(residual->input_embedding(k).is_alias_of(residual->code_embeddings));
  }
  // Predicting layer 2 trains the rows that embed layer-2 codes when predicting layer 3.
  const torch::Tensor codes = torch::randint(kCodes, {1, 4, 6}, torch::kInt64);
  const TextContext text = residual->backbone->encode_text(random_text(1));
  residual(codes, torch::tensor({2}, torch::kInt64), torch::zeros({1}, torch::kInt64), torch::zeros({1, 6}, torch::kBool), text)
      .sum().backward();
  const torch::Tensor grad = residual->code_embeddings.grad();
  EXPECT_GT(grad[2].abs().sum().item<double>(), 0.0);  // as the output projection
  EXPECT_GT(grad[0].abs().sum().item<double>(), 0.0);  // as an input
  EXPECT_EQ(grad[3].abs().sum().item<double>(), 0.0);  // layer 3: neither input nor output here
}

// A batch whose samples predict different layers: each sample's logits and its share of
// the gradient are those it gets alone (one layer a pass, as decoding runs).
TEST(ResidualTransformer, SamplesOfDifferentLayersGetWhatEachGetsAlone) {
  torch::manual_seed(21);
  ResidualTransformer residual(ResidualTransformerOptions().codebook_size(kCodes).num_quantizers(4).backbone(backbone(ConditionMode::kCrossAttention, 1)));
  const int64_t b = 5, length = 6;
  const torch::Tensor codes = torch::randint(kCodes, {b, 4, length}, torch::kInt64);
  const torch::Tensor layers = torch::tensor({1, 3, 2, 1, 3}, torch::kInt64);
  const torch::Tensor memory = torch::tensor({0, 2, 0, 3, 1}, torch::kInt64);
  const torch::Tensor padding = torch::zeros({b, length}, torch::kBool);
  const text::TextFeatures text = random_text(b);
  const torch::Tensor weights = torch::randn({b, length, kCodes});
  const auto run = [&](int64_t first, int64_t n) {
    text::TextFeatures part;
    part.pooled = text.pooled.narrow(0, first, n);
    part.tokens = text.tokens.narrow(0, first, n);
    part.padding_mask = text.padding_mask.narrow(0, first, n);
    residual->zero_grad();
    const torch::Tensor logits = residual(codes.narrow(0, first, n), layers.narrow(0, first, n), memory.narrow(0, first, n),
                                          padding.narrow(0, first, n), residual->backbone->encode_text(part));
    (logits * weights.narrow(0, first, n)).sum().backward();
    return std::make_pair(logits.detach(), residual->code_embeddings.grad().clone());
  };
  const auto [together, gradient] = run(0, b);
  torch::Tensor summed = torch::zeros_like(gradient);
  for (int64_t i = 0; i < b; ++i) {
    const auto [alone, share] = run(i, 1);
    EXPECT_LT(max_abs_diff(together[i], alone[0]), 1e-5) << "sample " << i;
    summed += share;
  }
  EXPECT_LT(max_abs_diff(gradient, summed), 1e-5);
  EXPECT_GT(gradient[3].abs().sum().item<double>(), 0.0);  // layer 3 predicted by samples 1 and 4
}

// The input sums, on the bag that trains them and on the CPU rows of inference: each
// position's codes of the layers it sees, exactly.
TEST(ResidualTransformer, InputSumsAreTheSeenCodesEmbeddingsWithAndWithoutGradients) {
  torch::manual_seed(23);
  ResidualTransformer residual(ResidualTransformerOptions().codebook_size(kCodes).num_quantizers(4).backbone(backbone(ConditionMode::kCrossAttention, 1)));
  const int64_t b = 3, length = 7;
  const torch::Tensor codes = torch::randint(kCodes, {b, 4, length}, torch::kInt64);
  const torch::Tensor layers = torch::tensor({1, 3, 2}, torch::kInt64), memory = torch::tensor({0, 2, 7}, torch::kInt64);
  const torch::Tensor trained = residual->summed_embeddings(codes, layers, memory);
  ASSERT_TRUE(trained.requires_grad());  // the embedding bag
  torch::Tensor inferred;
  {
    torch::NoGradGuard no_grad;
    inferred = residual->summed_embeddings(codes, layers, memory);
  }
  EXPECT_TRUE(inferred.equal(trained.detach()));
  torch::Tensor expected = torch::zeros({b, length, 32});
  for (int64_t s = 0; s < b; ++s)
    for (int64_t i = 0; i < length; ++i)
      for (int64_t j = 0; j < layers[s].item<int64_t>() + (i < memory[s].item<int64_t>() ? 1 : 0); ++j)
        expected[s][i] += residual->input_embedding(j)[codes[s][j][i].item<int64_t>()].detach();
  EXPECT_LT(max_abs_diff(inferred, expected), 1e-6);
}

// Which codes a position sees: layers below k everywhere, layer k too on memory positions.
TEST(ResidualTransformer, SeesLayersBelowItsOwnAndItsOwnOnMemoryPositions) {
  torch::manual_seed(22);
  ResidualTransformer residual(ResidualTransformerOptions().codebook_size(kCodes).num_quantizers(4).backbone(backbone(ConditionMode::kCrossAttention, 1)));
  residual->eval();
  torch::NoGradGuard no_grad;
  const torch::Tensor codes = torch::randint(kCodes, {1, 4, 6}, torch::kInt64);
  const TextContext text = residual->backbone->encode_text(random_text(1));
  const auto logits = [&](const torch::Tensor& c) {
    return residual(c, torch::tensor({2}, torch::kInt64), torch::tensor({2}, torch::kInt64),
                    torch::zeros({1, 6}, torch::kBool), text);
  };
  const torch::Tensor reference = logits(codes);
  const auto changes = [&](int64_t layer, int64_t position) {
    torch::Tensor c = codes.clone();
    c[0][layer][position] = (c[0][layer][position] + 5) % kCodes;
    return max_abs_diff(logits(c), reference) > 1e-6;
  };
  EXPECT_TRUE(changes(1, 4));   // a layer below k at a target position
  EXPECT_TRUE(changes(2, 0));   // layer k at a memory position
  EXPECT_FALSE(changes(2, 4));  // layer k at a target position: what is predicted
  EXPECT_FALSE(changes(3, 0));  // above k, even on memory
}

TEST(Transformers, SaveLoadRoundTripGivesIdenticalLogits) {
  MaskTransformer a(MaskTransformerOptions().codebook_size(kCodes).backbone(backbone(ConditionMode::kInContext, 2)));
  MaskTransformer b(MaskTransformerOptions().codebook_size(kCodes).backbone(backbone(ConditionMode::kInContext, 2)));
  torch::serialize::OutputArchive out;
  a->save(out);
  std::stringstream stream;
  out.save_to(stream);
  torch::serialize::InputArchive in;
  in.load_from(stream);
  b->load(in);
  a->eval();
  b->eval();
  torch::NoGradGuard no_grad;
  const text::TextFeatures text = random_text(2);
  const torch::Tensor ids = torch::randint(kCodes, {2, 8}, torch::kInt64), memory = torch::tensor({0, 2}, torch::kInt64);
  EXPECT_TRUE(a(ids, memory, a->backbone->encode_text(text)).equal(b(ids, memory, b->backbone->encode_text(text))));
}

TEST(LengthEstimator, LearnsADistributionOverTokenCountsFromText) {
  LengthEstimator length(LengthEstimatorOptions().text_dim(12).hidden(32).max_tokens(49));
  const torch::Tensor texts = torch::randn({3, 12});
  EXPECT_EQ(length(texts).sizes(), (std::vector<int64_t>{3, 50}));  // counts 0..max_tokens
  // Three captions with their own lengths: after a little training each one's most
  // likely count is its own, so the estimator reads the text, not a prior.
  const torch::Tensor counts = torch::tensor({4, 25, 49}, torch::kInt64);
  torch::optim::Adam optimizer(length->parameters(), torch::optim::AdamOptions(1e-2));
  for (int step = 0; step < 200; ++step) {
    const torch::Tensor loss = torch::cross_entropy_loss(length(texts), counts);
    optimizer.zero_grad();
    loss.backward();
    optimizer.step();
  }
  length->eval();
  torch::NoGradGuard no_grad;
  const torch::Tensor probabilities = torch::softmax(length(texts), -1);
  EXPECT_TRUE(probabilities.sum(-1).allclose(torch::ones({3})));
  EXPECT_TRUE(probabilities.argmax(-1).equal(counts));
}

TEST(TokenLayout, RowsAreMemoryThenTargetThenPaddingToAMultipleOfR) {
  EXPECT_EQ(padded_to_compression(9, 4), 12);
  EXPECT_EQ(padded_to_compression(8, 4), 8);
  EXPECT_EQ(padded_to_compression(0, 4), 0);
  EXPECT_EQ(padded_to_compression(5, 1), 5);
  const TokenLayout layout = TokenLayout::of(torch::tensor({int64_t{0}, int64_t{4}}), torch::tensor({int64_t{3}, int64_t{5}}), 4);
  ASSERT_EQ(layout.length(), 12);  // the longer row ends at 9
  const torch::Tensor positions = torch::arange(12);
  EXPECT_TRUE(layout.target[0].equal(positions.lt(3)));
  EXPECT_TRUE(layout.padding[0].equal(positions.ge(3)));
  EXPECT_TRUE(layout.target[1].equal(positions.ge(4) & positions.lt(9)));
  EXPECT_TRUE(layout.padding[1].equal(positions.ge(9)));
  EXPECT_TRUE(layout.memory_lengths.equal(torch::tensor({int64_t{0}, int64_t{4}})));
  EXPECT_EQ(TokenLayout::of(torch::zeros({0}, torch::kInt64), torch::zeros({0}, torch::kInt64), 2).length(), 0);
}

TEST(TokenBatch, LaysOutMemoryTargetAndPadding) {
  train::TokenDataset data;
  data.num_quantizers = 2;
  data.items.push_back({torch::arange(40).view({2, 20}), 0, {"a"}});
  data.items.push_back({torch::arange(100, 124).view({2, 12}), 6, {"b", "c"}});  // 6 context tokens
  for (int trial = 0; trial < 50; ++trial) {
    const train::TokenBatch b = train::make_batch(data, {0, 1}, {1.0, 4, 2, 49});
    for (int64_t i = 0; i < 2; ++i) {
      const int64_t m = b.layout.memory_lengths[i].item<int64_t>();
      EXPECT_EQ(m % 2, 0);
      EXPECT_GE(m, 2);
      EXPECT_LE(m, 4);
      EXPECT_EQ(b.layout.target[i].narrow(0, 0, m).sum().item<int64_t>(), 0);
      EXPECT_TRUE((b.layout.target[i] | b.layout.padding[i]).narrow(0, m, b.codes.size(2) - m).all().item<bool>());
    }
    EXPECT_EQ(b.codes.size(2) % 2, 0);
    // Item 1: memory ends where its context ends, the target is the rest (6 tokens).
    const int64_t m1 = b.layout.memory_lengths[1].item<int64_t>();
    EXPECT_EQ(b.layout.target[1].sum().item<int64_t>(), 6);
    EXPECT_EQ(b.codes[1][0][m1].item<int64_t>(), 106);
    EXPECT_EQ(b.codes[1][1][m1 - 1].item<int64_t>(), 117);
    EXPECT_TRUE(b.captions[1] == "b" || b.captions[1] == "c");
  }
  const train::TokenBatch none = train::make_batch(data, {0}, {0.0, 4, 2, 8});
  EXPECT_EQ(none.layout.memory_lengths[0].item<int64_t>(), 0);
  EXPECT_EQ(none.layout.target[0].sum().item<int64_t>(), 8);  // capped at max_target_tokens
}

}  // namespace
}  // namespace ms::model
