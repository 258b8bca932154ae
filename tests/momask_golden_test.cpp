// Golden tests against MoMask's own modules (github.com/EricGuo5513/momask-codes):
// tests/fixtures/momask_small.json holds what its ResidualVQ and ResidualTransformer
// computed on small fixed inputs (scripts/make_momask_fixture.py, which names the commit).
// Compared is what both define the same way; where this framework differs on purpose, the
// test says so and checks our side of the difference.
#include <gtest/gtest.h>
#include <torch/torch.h>

#include <algorithm>
#include <fstream>
#include <functional>
#include <nlohmann/json.hpp>
#include <vector>

#include "src/model/transformer/residual_transformer.h"
#include "src/model/vq/rvq.h"
#include "tests/test_support.h"

namespace ms::model {
namespace {

const nlohmann::json& fixture() {
  static const nlohmann::json parsed = [] {
    std::ifstream file(test::source_dir() / "tests" / "fixtures" / "momask_small.json");
    return nlohmann::json::parse(file);
  }();
  return parsed;
}

// A nested JSON list as a tensor of its shape.
torch::Tensor tensor(const nlohmann::json& nested, torch::Dtype dtype = torch::kFloat) {
  std::vector<int64_t> shape;
  for (const nlohmann::json* level = &nested; level->is_array(); level = &level->front()) shape.push_back(level->size());
  std::vector<double> values;
  const std::function<void(const nlohmann::json&)> flatten = [&](const nlohmann::json& j) {
    if (!j.is_array()) return values.push_back(j.get<double>());
    for (const auto& item : j) flatten(item);
  };
  flatten(nested);
  return torch::tensor(values, torch::kFloat64).view(shape).to(dtype);
}

double max_abs_diff(const torch::Tensor& a, const torch::Tensor& b) { return (a - b).abs().max().item<double>(); }

// MoMask's quantizer state as given to its layers (init_codebook: count 1, sum = code).
ResidualVQ momask_quantizer(const nlohmann::json& f) {
  ResidualVQOptions options(f["code_dim"].get<int64_t>(), f["num_quantizers"].get<int64_t>(),
                            f["codebook_size"].get<int64_t>());
  // MoMask divides the EMA sums by the raw counts (ours smooths them, see below) and
  // resets a code whose count falls below 1 (ours too).
  options.ema_decay(f["ema_decay"].get<double>()).laplace_epsilon(0.0).dead_code_threshold(1.0);
  options.quantizer_dropout_prob(0.0).code_mask_fraction(0.0);
  ResidualVQ rvq(options);
  torch::NoGradGuard no_grad;
  const torch::Tensor books = tensor(f["codebooks"]);
  for (auto& buffer : rvq->named_buffers()) {
    if (buffer.key() == "codebooks" || buffer.key() == "embed_sums") buffer.value().copy_(books);
    if (buffer.key() == "cluster_sizes") buffer.value().fill_(1.0);
    if (buffer.key() == "initialised") buffer.value().fill_(true);
  }
  return rvq;
}

TEST(MomaskGolden, ResidualQuantizerChoosesTheSameCodesAndSum) {
  const nlohmann::json& f = fixture()["rvq"];
  ResidualVQ rvq = momask_quantizer(f);
  rvq->eval();
  const torch::Tensor latents = tensor(f["latents"]);
  const torch::Tensor codes = rvq->quantize(latents);
  EXPECT_TRUE(torch::equal(codes, tensor(f["codes"], torch::kLong)));
  EXPECT_LT(max_abs_diff(rvq->dequantize(codes), tensor(f["quantized"])), 1e-6);
  const ResidualVQOutput out = rvq->forward(latents);
  EXPECT_TRUE(torch::equal(out.indices, tensor(f["codes"], torch::kLong)));
  EXPECT_LT(max_abs_diff(out.quantized, tensor(f["quantized"])), 1e-6);
}

// One training step at temperature 0 (MoMask trains at 0.5: it samples each code by
// Gumbel-max over the negative distances, RVQVAE.forward; ours takes the nearest). MoMask
// updates each layer's codebook inside its forward, after choosing that layer's codes;
// ours gathers the statistics and updates once per step: the same EMA either way.
TEST(MomaskGolden, OneTrainingStepMakesTheSameEmaCodebooks) {
  const nlohmann::json& f = fixture()["rvq"];
  ResidualVQ rvq = momask_quantizer(f);
  rvq->train();
  const torch::Tensor latents = tensor(f["latents"]).requires_grad_(true);
  const ResidualVQOutput out = rvq->forward(latents);
  EXPECT_TRUE(torch::equal(out.indices, tensor(f["codes"], torch::kLong)));
  rvq->update_codebooks();
  for (int64_t layer = 0; layer < rvq->options.num_quantizers(); ++layer) {
    SCOPED_TRACE(layer);
    EXPECT_LT(max_abs_diff(rvq->ema_counts(layer), tensor(f["ema_counts_after_step"][layer])), 1e-6);
    EXPECT_LT(max_abs_diff(rvq->ema_sums(layer), tensor(f["ema_sums_after_step"][layer])), 1e-6);
    EXPECT_LT(max_abs_diff(rvq->codebook(layer), tensor(f["codebooks_after_step"][layer])), 1e-6);
  }
  // The gradient to the encoder differs on purpose. MoMask's sum of per-layer
  // straight-through estimators passes it once per active layer (×Q, recorded in the
  // fixture); ours is the paper's single straight-through estimator (identity), so the
  // commitment term keeps its stated weight against the reconstruction's gradient.
  const torch::Tensor outgoing = tensor(f["outgoing_gradient"]);
  (out.quantized * outgoing).sum().backward();
  EXPECT_LT(max_abs_diff(latents.grad(), outgoing), 1e-6);
  EXPECT_LT(max_abs_diff(tensor(f["input_gradient"]), outgoing * static_cast<double>(rvq->options.num_quantizers())),
            1e-5);
}

// Laplace smoothing (ours, ε = 1e-5) moves each code by about K·ε/total of itself: the
// same step's codebooks then differ from MoMask's, by less than 1e-5 here.
TEST(MomaskGolden, LaplaceSmoothingMovesTheStepLessThanItsBound) {
  const nlohmann::json& f = fixture()["rvq"];
  ResidualVQ rvq = momask_quantizer(f);
  rvq->options.laplace_epsilon(ResidualVQOptions().laplace_epsilon());
  rvq->train();
  rvq->forward(tensor(f["latents"]));
  rvq->update_codebooks();
  double largest = 0.0;
  for (int64_t layer = 0; layer < rvq->options.num_quantizers(); ++layer)
    largest = std::max(largest, max_abs_diff(rvq->codebook(layer), tensor(f["codebooks_after_step"][layer])));
  EXPECT_GT(largest, 0.0);  // the smoothing acts
  EXPECT_LT(largest, 1e-5);
}

// MoMask with share_weight (its README's residual command): token_embed_weight embeds
// layers 0..Q-2, output_proj_weight projects to layers 1..Q-1, and the two share the
// rows of layers 1..Q-2. Ours holds the same as one (Q, K, width) table. MoMask embeds in
// code_dim and maps that to its width by a linear layer; ours embeds in the width itself,
// so the comparison takes width = code_dim. MoMask's padding token (row K) has no
// counterpart (ours masks padded positions): compared are the valid positions.
ResidualTransformer momask_residual_transformer(const nlohmann::json& f) {
  const int64_t q = f["num_quantizers"].get<int64_t>(), width = f["width"].get<int64_t>();
  ResidualTransformer model(ResidualTransformerOptions().codebook_size(f["codebook_size"].get<int64_t>()).num_quantizers(q).backbone(
      TransformerOptions().width(width).layers(1).heads(2).ffn_width(16).dropout(0.0).compression(1).max_tokens(16)
          .text_width(8).text_pooled_dim(8)));
  const torch::Tensor embed = tensor(f["token_embed_weight"]), project = tensor(f["output_proj_weight"]);
  torch::NoGradGuard no_grad;
  model->code_embeddings.narrow(0, 0, q - 1).copy_(embed);
  model->code_embeddings[q - 1].copy_(project[q - 2]);
  return model;
}

TEST(MomaskGolden, ResidualTransformerSharesOneTableForEmbeddingAndProjection) {
  const nlohmann::json& f = fixture()["residual_transformer"];
  const int64_t q = f["num_quantizers"].get<int64_t>();
  const torch::Tensor embed = tensor(f["token_embed_weight"]), project = tensor(f["output_proj_weight"]);
  // MoMask's own sharing, which our single table relies on.
  EXPECT_TRUE(torch::equal(project.narrow(0, 0, q - 2), embed.narrow(0, 1, q - 2)));
  ResidualTransformer model = momask_residual_transformer(f);
  for (int64_t layer = 1; layer < q; ++layer)
    EXPECT_TRUE(torch::equal(model->output_projection(layer), project[layer - 1])) << layer;
  for (int64_t layer = 0; layer + 1 < q; ++layer)
    EXPECT_TRUE(torch::equal(model->input_embedding(layer), embed[layer])) << layer;
}

TEST(MomaskGolden, ResidualTransformerSumsTheLayersBelowAsMomaskDoes) {
  const nlohmann::json& f = fixture()["residual_transformer"];
  ResidualTransformer model = momask_residual_transformer(f);
  const torch::Tensor codes = tensor(f["codes"], torch::kLong), layers = tensor(f["layers"], torch::kLong);
  const torch::Tensor lengths = tensor(f["lengths"], torch::kLong), expected = tensor(f["summed"]);
  const torch::Tensor no_memory = torch::zeros_like(layers);
  for (const bool grad : {false, true}) {  // the inference path and the training path
    SCOPED_TRACE(grad ? "with gradients" : "without gradients");
    torch::AutoGradMode mode(grad);
    const torch::Tensor summed = model->summed_embeddings(codes, layers, no_memory).detach();
    for (int64_t b = 0; b < codes.size(0); ++b) {
      const int64_t valid = lengths[b].item<int64_t>();
      EXPECT_LT(max_abs_diff(summed[b].narrow(0, 0, valid), expected[b].narrow(0, 0, valid)), 1e-6) << b;
    }
  }
  // The fixture's layers are all different, so the sums differ by layer: a test that
  // would miss an off-by-one in the layers summed.
  EXPECT_EQ(std::get<0>(torch::_unique(layers)).numel(), layers.numel());
}

TEST(MomaskGolden, ResidualTransformerProjectsStatesAsMomaskDoes) {
  const nlohmann::json& f = fixture()["residual_transformer"];
  ResidualTransformer model = momask_residual_transformer(f);
  torch::NoGradGuard no_grad;
  // Position by position, so padded positions compare too (without MoMask's padding row).
  const torch::Tensor logits = model->project_to_codes(tensor(f["states"]), tensor(f["layers"], torch::kLong));
  EXPECT_LT(max_abs_diff(logits, tensor(f["logits"])), 1e-6);
}

}  // namespace
}  // namespace ms::model
