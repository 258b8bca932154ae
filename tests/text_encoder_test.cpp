// Text encoders: attention against LibTorch's own MultiheadAttention, CLIP's text tower
// (names, sizes, causality, padding), loading weights from a TorchScript archive, the
// word vocabulary, the TextEncoder interface and the feature cache.
#include "src/text/text_encoder.h"

#include <gtest/gtest.h>
#include <nlohmann/json.hpp>
#include <torch/script.h>
#include <torch/torch.h>

#include <fstream>
#include <set>
#include <string>
#include <vector>

#include "src/model/nn/attention.h"
#include "src/model/inference_weights.h"
#include "src/model/nn/precision.h"
#include "src/text/clip_weights.h"
#include "src/text/feature_cache.h"
#include "src/util/error.h"
#include "src/util/libtorch_compat.h"
#include "tests/test_support.h"

namespace ms::text {
namespace {

namespace fs = std::filesystem;

double max_abs_diff(const torch::Tensor& a, const torch::Tensor& b) { return (a - b).abs().max().item<double>(); }

TextTransformerOptions small_tower() {
  return TextTransformerOptions().vocab_size(300).context_length(16).width(128).layers(2).heads(2).embed_dim(32);
}

text::TextEncoderOptions small_config() {
  text::TextEncoderOptions o = text::TextEncoderOptions();
  o.encoder = "small";
  o.width = 32;
  o.layers = 2;
  o.heads = 4;
  o.embed_dim = 16;
  o.context_length = 12;
  return o;
}

const std::vector<std::string> kCaptions = {"a person walks forward", "a person jumps", "someone waves the right hand",
                                            "a person walks in a circle", "kick"};

// ------------------------------------------------------------------------ attention

// LibTorch's MultiheadAttention with the parameters of `ours`, whose (zero-initialised)
// biases are made random first so that they count.
torch::nn::MultiheadAttention reference_for(model::MultiheadAttention& ours) {
  const int64_t w = ours->options.width();
  torch::nn::MultiheadAttention reference(torch::nn::MultiheadAttentionOptions(w, ours->options.heads()));
  torch::NoGradGuard no_grad;
  ours->in_proj_bias.copy_(torch::randn({3 * w}));
  ours->out_proj->bias.copy_(torch::randn({w}));
  reference->in_proj_weight.copy_(ours->in_proj_weight);
  reference->in_proj_bias.copy_(ours->in_proj_bias);
  reference->out_proj->weight.copy_(ours->out_proj->weight);
  reference->out_proj->bias.copy_(ours->out_proj->bias);
  return reference;
}

TEST(Attention, MatchesLibTorchMultiheadAttention) {
  model::MultiheadAttention ours(model::AttentionOptions(24, 4));
  torch::nn::MultiheadAttention reference = reference_for(ours);
  torch::NoGradGuard no_grad;

  const torch::Tensor x = torch::randn({3, 7, 24}), context = torch::randn({3, 5, 24});
  const torch::Tensor padding = torch::zeros({3, 5}, torch::kBool).index_put_({1, 4}, true);
  // Cross-attention with key padding; LibTorch's layout is (T, B, E).
  auto expected = std::get<0>(reference->forward(x.transpose(0, 1), context.transpose(0, 1), context.transpose(0, 1),
                                                 padding)).transpose(0, 1);
  EXPECT_LT(max_abs_diff(ours(x, context, model::padding_bias(padding, torch::kFloat)), expected), 1e-5);
  // Causal self-attention.
  const torch::Tensor causal = model::causal_bias(7, x.options());
  auto expected_self = std::get<0>(reference->forward(x.transpose(0, 1), x.transpose(0, 1), x.transpose(0, 1), {},
                                                      true, causal)).transpose(0, 1);
  EXPECT_LT(max_abs_diff(ours(x, x, causal), expected_self), 1e-5);
}

// Backward through the split of the packed projection into queries, keys and values
// (self-attention) or keys and values (cross-attention) gives LibTorch's gradients.
TEST(Attention, GradientsMatchLibTorchMultiheadAttention) {
  model::MultiheadAttention ours(model::AttentionOptions(24, 4));
  torch::nn::MultiheadAttention reference = reference_for(ours);
  const torch::Tensor x = torch::randn({3, 7, 24}), context = torch::randn({3, 5, 24});
  const torch::Tensor upstream = torch::randn({3, 7, 24});
  for (const bool self : {true, false}) {
    SCOPED_TRACE(self ? "self-attention" : "cross-attention");
    const torch::Tensor x_ours = x.clone().requires_grad_(), x_reference = x.clone().requires_grad_();
    const torch::Tensor c_ours = context.clone().requires_grad_(), c_reference = context.clone().requires_grad_();
    ours->zero_grad();
    reference->zero_grad();
    (ours(x_ours, self ? x_ours : c_ours) * upstream).sum().backward();
    const torch::Tensor q = x_reference.transpose(0, 1), kv = (self ? x_reference : c_reference).transpose(0, 1);
    (std::get<0>(reference->forward(q, kv, kv)).transpose(0, 1) * upstream).sum().backward();
    EXPECT_LT(max_abs_diff(ours->in_proj_weight.grad(), reference->in_proj_weight.grad()), 1e-5);
    EXPECT_LT(max_abs_diff(ours->in_proj_bias.grad(), reference->in_proj_bias.grad()), 1e-5);
    EXPECT_LT(max_abs_diff(x_ours.grad(), x_reference.grad()), 1e-5);
    if (!self) EXPECT_LT(max_abs_diff(c_ours.grad(), c_reference.grad()), 1e-5);
    // Every row block of the packed projection gets a gradient: queries, keys, values.
    for (int64_t part = 0; part < 3; ++part)
      EXPECT_GT(ours->in_proj_weight.grad().narrow(0, 24 * part, 24).abs().sum().item<double>(), 0.0);
  }
}

TEST(Attention, CachedKeyValuesGiveTheSameOutput) {
  model::MultiheadAttention attention(model::AttentionOptions(16, 2));
  torch::NoGradGuard no_grad;
  const torch::Tensor x = torch::randn({2, 4, 16}), context = torch::randn({2, 9, 16});
  const model::KeyValue kv = attention->project_key_value(context);
  EXPECT_EQ(max_abs_diff(attention->attend(x, kv), attention(x, context)), 0.0);
  // Self-attention's one product for queries, keys and values is the two products'.
  EXPECT_LT(max_abs_diff(attention(x, x), attention->attend(x, attention->project_key_value(x.clone()))), 1e-6);
}

// Under bfloat16 autocast the attention stays within bfloat16's rounding of LibTorch's
// float32 MultiheadAttention (its softmax in float32: precision.h).
TEST(Attention, BFloat16AutocastStaysWithinItsRounding) {
  model::MultiheadAttention ours(model::AttentionOptions(32, 4));
  torch::nn::MultiheadAttention reference = reference_for(ours);
  torch::NoGradGuard no_grad;
  ours->eval();
  const torch::Tensor x = torch::randn({3, 5, 32}), context = torch::randn({3, 7, 32});
  const torch::Tensor padding = torch::zeros({3, 7}, torch::kBool).index_put_({1, 6}, true);
  const torch::Tensor expected = std::get<0>(reference->forward(x.transpose(0, 1), context.transpose(0, 1),
                                                                context.transpose(0, 1), padding)).transpose(0, 1);
  torch::Tensor y;
  {
    const model::PrecisionScope bfloat16(model::Precision::kBFloat16, torch::kCPU);
    y = ours(x, context, model::padding_bias(padding, torch::kFloat));
  }
  EXPECT_LT(max_abs_diff(y.to(torch::kFloat), expected), 0.03 * expected.abs().max().item<double>());
}

// Dropout on the attention weights acts in training only.
TEST(Attention, DropoutActsInTrainingOnly) {
  model::MultiheadAttention ours(model::AttentionOptions(24, 4).dropout(0.5));
  torch::nn::MultiheadAttention reference = reference_for(ours);
  torch::NoGradGuard no_grad;
  const torch::Tensor x = torch::randn({3, 7, 24}), context = torch::randn({3, 5, 24});
  reference->eval();
  const torch::Tensor expected =
      std::get<0>(reference->forward(x.transpose(0, 1), context.transpose(0, 1), context.transpose(0, 1))).transpose(0, 1);
  ours->eval();
  EXPECT_LT(max_abs_diff(ours(x, context), expected), 1e-5);
  ours->train();
  EXPECT_GT(max_abs_diff(ours(x, context), expected), 1e-2);
}

// The reference path runs LibTorch's fused attention where the LibTorch has one (2.1 on:
// src/util/libtorch_compat.h), its softmax(q·kᵀ·scale + bias)·v; else the products.
TEST(Attention, FusedAttentionIsLibTorchsWhereItHasOne) {
  const torch::Tensor q = torch::randn({2, 3, 4, 8}), k = torch::randn({2, 3, 5, 8}), v = torch::randn({2, 3, 5, 8});
  const torch::Tensor bias = model::padding_bias(torch::zeros({2, 5}, torch::kBool).index_put_({1, 4}, true), torch::kFloat);
  const torch::Tensor fused = compat::fused_attention(q, k, v, bias, 0.0, 0.25);
#ifdef MS_TORCH_SDPA
  ASSERT_TRUE(fused.defined());
  EXPECT_LT(max_abs_diff(fused, torch::matmul(torch::softmax(torch::matmul(q, k.transpose(-2, -1)) * 0.25 + bias, -1), v)),
            1e-5);
#else
  EXPECT_FALSE(fused.defined());
#endif
}

// ---------------------------------------------------------------------- text tower

TEST(TextTransformer, HasClipsNamesAndViTB32Size) {
  TextTransformer clip(TextTransformerOptions{});
  int64_t count = 0;
  std::set<std::string> names;
  for (const auto& p : clip->named_parameters()) {
    count += p.value().numel();
    names.insert(p.key());
  }
  // 63,165,952 is the published size of Hugging Face's CLIPTextModel for ViT-B/32 (no
  // text_projection); with the 512 x 512 projection: 63,428,096.
  EXPECT_EQ(count, 63428096);
  EXPECT_EQ(names.size(), 5u + 12u * 12u);
  for (const char* name : {"token_embedding.weight", "positional_embedding", "text_projection", "ln_final.weight",
                           "transformer.resblocks.0.ln_1.weight", "transformer.resblocks.0.attn.in_proj_weight",
                           "transformer.resblocks.0.attn.in_proj_bias", "transformer.resblocks.11.attn.out_proj.weight",
                           "transformer.resblocks.11.mlp.c_fc.weight", "transformer.resblocks.11.mlp.c_proj.bias",
                           "transformer.resblocks.11.ln_2.bias"})
    EXPECT_TRUE(names.count(name)) << name;
}

TEST(TextTransformer, IsCausalAndIndependentOfPadding) {
  TextTransformer tower(small_tower());
  torch::NoGradGuard no_grad;
  const torch::Tensor ids = torch::randint(1, 300, {1, 10}, torch::kInt64);
  const TextFeatures whole = tower(ids, torch::tensor({9}, torch::kInt64));
  EXPECT_EQ(whole.tokens.sizes(), (std::vector<int64_t>{1, 10, 128}));
  EXPECT_EQ(whole.pooled.sizes(), (std::vector<int64_t>{1, 32}));

  // Changing token 6 leaves the states of positions 0..5 unchanged, and changes position 6.
  torch::Tensor changed = ids.clone();
  changed[0][6] = (ids[0][6].item<int64_t>() % 299) + 1;
  const TextFeatures other = tower(changed, torch::tensor({9}, torch::kInt64));
  EXPECT_LT(max_abs_diff(other.tokens.narrow(1, 0, 6), whole.tokens.narrow(1, 0, 6)), 1e-6);
  EXPECT_GT(max_abs_diff(other.tokens.narrow(1, 6, 1), whole.tokens.narrow(1, 6, 1)), 1e-3);

  // A caption ending at 5 gives the same pooled feature alone (length 6) or padded to 10.
  const TextFeatures alone = tower(ids.narrow(1, 0, 6), torch::tensor({5}, torch::kInt64));
  const TextFeatures padded = tower(ids, torch::tensor({5}, torch::kInt64));
  EXPECT_LT(max_abs_diff(alone.pooled, padded.pooled), 1e-5);
  EXPECT_EQ(padded.padding_mask.sum().item<int64_t>(), 4);
  EXPECT_FALSE(padded.padding_mask[0][5].item<bool>());
}

// --------------------------------------------------------------- TorchScript weights

// A TorchScript archive holding `tower`'s tensors under CLIP's names (as float16, as
// OpenAI ships them), plus visual-tower tensors the loader must ignore.
void save_clip_like_archive(TextTransformer& tower, const fs::path& path, const std::string& skip = "",
                            const std::string& reshape = "") {
  torch::jit::Module root("__torch__.CLIP");
  int classes = 0;  // TorchScript class names must be identifiers: "0" (a list index) is not
  for (const auto& p : tower->named_parameters()) {
    if (p.key() == skip) continue;
    std::vector<std::string> parts;
    for (size_t start = 0, dot; start <= p.key().size(); start = dot + 1) {
      dot = p.key().find('.', start);
      if (dot == std::string::npos) dot = p.key().size();
      parts.push_back(p.key().substr(start, dot - start));
    }
    torch::jit::Module node = root;
    for (size_t i = 0; i + 1 < parts.size(); ++i) {
      if (!node.hasattr(parts[i])) node.register_module(parts[i], torch::jit::Module("__torch__.Node" + std::to_string(classes++)));
      node = node.attr(parts[i]).toModule();
    }
    torch::Tensor value = p.value().detach().to(torch::kHalf);
    if (p.key() == reshape) value = value.narrow(0, 0, value.size(0) - 1);
    node.register_parameter(parts.back(), value, false);
  }
  torch::jit::Module visual("__torch__.VisionTransformer");
  visual.register_parameter("conv1_weight", torch::randn({8, 3, 4, 4}).to(torch::kHalf), false);
  root.register_module("visual", visual);
  root.register_parameter("logit_scale", torch::ones({}), false);
  root.save(path.string());
}

TEST(ClipWeights, LoadsTheTextTowerByNameFromATorchScriptArchive) {
  ms::test::ScratchDir dir("clip_weights");
  TextTransformer reference(small_tower());
  {
    torch::NoGradGuard no_grad;  // the archive stores float16: compare against the rounded weights
    for (auto& p : reference->parameters()) p.copy_(p.to(torch::kHalf).to(torch::kFloat));
  }
  save_clip_like_archive(reference, dir / "clip.pt");
  TextTransformer loaded = load_clip_text_transformer(dir / "clip.pt");
  EXPECT_EQ(loaded->options.layers(), 2);
  EXPECT_EQ(loaded->options.heads(), 2);  // width 128 / 64, as CLIP's build_model
  EXPECT_EQ(loaded->options.context_length(), 16);
  EXPECT_EQ(loaded->options.embed_dim(), 32);
  torch::NoGradGuard no_grad;
  const torch::Tensor ids = torch::randint(1, 300, {2, 8}, torch::kInt64), ends = torch::tensor({7, 4}, torch::kInt64);
  EXPECT_EQ(max_abs_diff(loaded(ids, ends).pooled, reference(ids, ends).pooled), 0.0);
}

// An archive written by Python's torch.jit.trace of CLIP's own model code, in float16
// (scripts/make_clip_fixture.py): the loader finds the text tower by CLIP's names, and the
// C++ tower gives the pooled features CLIP's encode_text computed for the same ids.
TEST(ClipWeights, MatchesClipsOwnEncodeTextOnAnArchiveWrittenByPython) {
  const fs::path fixtures = ms::test::source_dir() / "tests" / "fixtures";
  TextTransformer tower = load_clip_text_transformer(fixtures / "clip_text_small.pt");
  EXPECT_EQ(tower->options.vocab_size(), 320);
  EXPECT_EQ(tower->options.context_length(), 16);
  EXPECT_EQ(tower->options.width(), 64);
  EXPECT_EQ(tower->options.layers(), 2);
  EXPECT_EQ(tower->options.heads(), 1);
  EXPECT_EQ(tower->options.embed_dim(), 32);
  std::ifstream file(fixtures / "clip_text_small.json");
  const nlohmann::json golden = nlohmann::json::parse(file);
  const auto rows = golden["ids"].get<std::vector<std::vector<int64_t>>>();
  const int64_t n = static_cast<int64_t>(rows.size());
  torch::Tensor ids = torch::zeros({n, 16}, torch::kInt64), ends = torch::zeros({n}, torch::kInt64);
  for (size_t i = 0; i < rows.size(); ++i) {
    for (size_t j = 0; j < rows[i].size(); ++j) ids[i][j] = rows[i][j];
    ends[i] = static_cast<int64_t>(rows[i].size()) - 1;
  }
  const auto expected = golden["pooled"].get<std::vector<std::vector<float>>>();
  torch::Tensor reference = torch::empty({n, 32});
  for (size_t i = 0; i < expected.size(); ++i)
    for (size_t j = 0; j < expected[i].size(); ++j) reference[i][j] = expected[i][j];
  torch::NoGradGuard no_grad;
  tower->eval();
  const torch::Tensor pooled = tower(ids, ends).pooled;
  EXPECT_LT(max_abs_diff(pooled, reference), 1e-4) << pooled << reference;
  EXPECT_GT(reference.abs().max().item<double>(), 0.1);  // not a near-zero output
}

TEST(ClipWeights, NamesTheMissingOrMisShapedTensor) {
  ms::test::ScratchDir dir("clip_weights_bad");
  TextTransformer tower(small_tower());
  save_clip_like_archive(tower, dir / "missing.pt", "transformer.resblocks.1.mlp.c_fc.bias");
  save_clip_like_archive(tower, dir / "shape.pt", "", "ln_final.weight");
  auto message = [](const fs::path& path) {
    try {
      load_clip_text_transformer(path);
    } catch (const DataError& e) {
      return std::string(e.what());
    }
    return std::string("no error");
  };
  EXPECT_NE(message(dir / "missing.pt").find("missing tensor 'transformer.resblocks.1.mlp.c_fc.bias'"),
            std::string::npos);
  EXPECT_NE(message(dir / "shape.pt").find("'ln_final.weight' has shape [127], expected [128]"), std::string::npos);
  std::ofstream(dir / "junk.pt") << "not an archive";
  EXPECT_NE(message(dir / "junk.pt").find("not a readable TorchScript archive"), std::string::npos);
  EXPECT_NE(message(dir / "absent.pt").find("not found"), std::string::npos);
}

// ------------------------------------------------------------------ word vocabulary

TEST(WordVocabulary, OrdersWordsByCountAndKeepsTheEndToken) {
  const WordVocabulary vocabulary = WordVocabulary::build({"A person walks.", "a person runs", "a dog"});
  // a(3) person(2) then count-1 words alphabetically: . dog runs walks
  EXPECT_EQ(vocabulary.words(), (std::vector<std::string>{"<pad>", "<start>", "<end>", "<unk>", "a", "person", ".",
                                                          "dog", "runs", "walks"}));
  EXPECT_EQ(vocabulary.tokenize("A person flies.", 77), (std::vector<int64_t>{1, 4, 5, 3, 6, 2}));
  EXPECT_EQ(vocabulary.tokenize("a a a a a a", 4), (std::vector<int64_t>{1, 4, 4, 2}));

  ms::test::ScratchDir dir("vocabulary");
  vocabulary.save(dir / "v.json");
  EXPECT_EQ(WordVocabulary::load(dir / "v.json").words(), vocabulary.words());
  std::ofstream(dir / "bad.json") << R"({"format": "motionstream-word-vocabulary", "words": ["x"]})";
  EXPECT_THROW(WordVocabulary::load(dir / "bad.json"), DataError);
}

// --------------------------------------------------------------------- TextEncoder

TEST(TextEncoder, SmallFrozenEncoderIsFixedByItsArtifacts) {
  ms::test::ScratchDir dir("encoder_frozen");
  auto first = TextEncoder::create(small_config(), dir.path(), kCaptions);
  EXPECT_TRUE(fs::exists(dir / "vocabulary.json"));
  EXPECT_TRUE(fs::exists(dir / "frozen_encoder.pt"));
  torch::manual_seed(99);  // another random state: the saved weights still decide
  auto second = TextEncoder::create(small_config(), dir.path(), {});
  EXPECT_EQ(first->identity(), second->identity());

  const TextFeatures batch = first->encode(kCaptions);
  EXPECT_EQ(batch.tokens.sizes(), (std::vector<int64_t>{5, 8, 32}));  // "a person walks in a circle" + start/end
  EXPECT_EQ(batch.pooled.sizes(), (std::vector<int64_t>{5, 16}));
  EXPECT_FALSE(batch.pooled.requires_grad());
  EXPECT_EQ(batch.tokens.masked_select(batch.padding_mask.unsqueeze(-1)).abs().sum().item<double>(), 0.0);
  // A caption's features do not depend on the batch it is in.
  const TextFeatures alone = second->encode({kCaptions[4]});
  EXPECT_LT(max_abs_diff(alone.pooled[0], batch.pooled[4]), 1e-5);
  EXPECT_LT(max_abs_diff(alone.tokens[0], batch.tokens[4].narrow(0, 0, 3)), 1e-5);
}

// With two threads a bfloat16 encoding of few tokens runs on a kernel team
// (kernels/kernel_team.h): the features are those of one thread, bit for bit.
TEST(TextEncoder, Bfloat16FeaturesAreTheSameOnOneAndTwoThreads) {
  ms::test::ScratchDir dir("encoder_threads");
  text::TextEncoderOptions options = small_config();
  options.width = 64;  // heads 16 wide, as the few-row attention takes them
  auto encoder = TextEncoder::create(options, dir.path(), kCaptions);
  model::store_matmul_weights_for_inference(*encoder->model, model::Precision::kBFloat16);
  const auto [one, two] = ms::test::on_one_then_two_threads([&] {
    torch::InferenceMode inference;
    const model::PrecisionScope scope(model::Precision::kBFloat16, c10::Device(c10::kCPU));
    return encoder->encode({kCaptions[2], kCaptions[4]});
  }, ms::test::TwoThreads::kOnARunningKernelTeam);
  EXPECT_TRUE(two.tokens.equal(one.tokens));
  EXPECT_TRUE(two.pooled.equal(one.pooled));
  EXPECT_GT(one.tokens.abs().sum().item<double>(), 0.0);
}

TEST(TextEncoder, TrainableEncoderPassesGradients) {
  ms::test::ScratchDir dir("encoder_trainable");
  text::TextEncoderOptions options = small_config();
  options.trainable = true;
  auto encoder = TextEncoder::create(options, dir.path(), kCaptions);
  EXPECT_FALSE(fs::exists(dir / "frozen_encoder.pt"));
  encoder->encode(kCaptions).pooled.pow(2).sum().backward();
  EXPECT_GT(encoder->model->token_embedding->weight.grad().abs().sum().item<double>(), 0.0);
}

TEST(TextEncoder, RejectsInconsistentConfig) {
  ms::test::ScratchDir dir("encoder_config");
  text::TextEncoderOptions clip = text::TextEncoderOptions();  // encoder: clip, no weights given
  try {
    TextEncoder::create(clip, dir.path(), kCaptions);
    FAIL() << "no error";
  } catch (const UsageError& e) {
    EXPECT_NE(std::string(e.what()).find("text.clip_weights"), std::string::npos);
  }
  text::TextEncoderOptions odd = small_config();
  odd.heads = 5;
  EXPECT_THROW(TextEncoder::create(odd, dir.path(), kCaptions), UsageError);
}

TEST(TextEncoder, ClipEncoderReadsBpeIdsAndArchiveWeights) {
  const char* const merges = "clip/clip/bpe_simple_vocab_16e6.txt.gz";
  MS_SAMPLE_DATA_OR_SKIP(merges);
  ms::test::ScratchDir dir("encoder_clip");
  TextTransformer tower(TextTransformerOptions().width(64).layers(1).embed_dim(16));  // CLIP's 49408 x 77 vocabulary
  save_clip_like_archive(tower, dir / "clip.pt");
  text::TextEncoderOptions options = text::TextEncoderOptions();
  options.clip_weights = (dir / "clip.pt").string();
  options.merges = (ms::test::sample_data_dir() / merges).string();
  auto encoder = TextEncoder::create(options, dir.path(), {});
  // "a photo of a cat": CLIP ids published in Hugging Face's CLIPTokenizer examples.
  EXPECT_EQ(encoder->token_ids("a photo of a cat"), (std::vector<int64_t>{49406, 320, 1125, 539, 320, 2368, 49407}));
  const TextFeatures f = encoder->encode({"a photo of a cat", "a person walks"});
  EXPECT_EQ(f.tokens.sizes(), (std::vector<int64_t>{2, 7, 64}));
  EXPECT_EQ(f.pooled.sizes(), (std::vector<int64_t>{2, 16}));
  EXPECT_EQ(encoder->end_token(), 49407);
}

// ---------------------------------------------------------------------- feature cache

TEST(TextFeatureCache, ServesTheSameFeaturesAndRebuildsForAnotherEncoder) {
  ms::test::ScratchDir dir("text_cache");
  auto encoder = TextEncoder::create(small_config(), dir.path(), kCaptions);
  const TextFeatures direct = encoder->encode(kCaptions);
  encoder->attach_cache(dir / "features.h5", kCaptions);
  const TextFeatures cached = encoder->encode(kCaptions);
  // Equal up to float rounding: the cache was computed in other batches (other BLAS blocking).
  EXPECT_LT(max_abs_diff(cached.pooled, direct.pooled), 1e-5);
  EXPECT_LT(max_abs_diff(cached.tokens, direct.tokens), 1e-5);
  EXPECT_TRUE(cached.padding_mask.equal(direct.padding_mask));

  const std::string identity = encoder->identity();
  auto encode = [&](const std::vector<std::string>& c) { return encoder->encode(c); };
  EXPECT_FALSE(TextFeatureCache::open(dir / "features.h5", identity, kCaptions, encode).rebuilt());
  EXPECT_TRUE(TextFeatureCache::open(dir / "features.h5", identity + "x", kCaptions, encode).rebuilt());
  EXPECT_EQ(TextFeatureCache::read(dir / "features.h5").encoder_identity(), identity + "x");
  EXPECT_TRUE(TextFeatureCache::open(dir / "features.h5", identity, {"a new caption"}, encode).rebuilt());

  std::ofstream(dir / "corrupt.h5") << "garbage";
  EXPECT_THROW(TextFeatureCache::read(dir / "corrupt.h5"), DataError);
  EXPECT_TRUE(TextFeatureCache::open(dir / "corrupt.h5", identity, kCaptions, encode).rebuilt());
  EXPECT_EQ(TextFeatureCache::read(dir / "corrupt.h5").size(), 5);
}

}  // namespace
}  // namespace ms::text
