#include "train/tokenizer_stage.h"

#include "eval/reconstruction.h"
#include "src/data/packed.h"
#include "src/motion/eigen_torch.h"
#include "src/motion/features.h"
#include "src/runtime/model_factory.h"
#include "src/util/error.h"
#include "train/collective.h"

namespace ms::train {

namespace {

model::RankAgreement rank_agreement(Collective& collective, uint64_t step_seed) {
  model::RankAgreement agreement;
  agreement.first_rank = collective.is_main();
  agreement.step_seed = step_seed;
  if (collective.world_size() > 1) {
    agreement.sum = [&collective](std::vector<torch::Tensor>& t) { collective.all_reduce_sum(t); };
    agreement.from_first = [&collective](std::vector<torch::Tensor>& t) { collective.broadcast_from_first(t); };
  }
  return agreement;
}

}  // namespace

TokenizerLoss tokenizer_loss(model::Tokenizer& tokenizer, const torch::Tensor& windows,
                             const train::TokenizerTrainingOptions& settings) {
  const int64_t window = windows.size(1);
  model::TokenizerOutput out = settings.double_round
                                   ? tokenizer->forward_double_round(windows, tokenizer->sample_split(window))
                                   : tokenizer->forward(windows);
  const torch::Tensor reconstruction = torch::smooth_l1_loss(out.reconstruction, windows);
  const torch::Tensor positions =
      torch::smooth_l1_loss(out.reconstruction.narrow(2, motion::feature_slice::kPositions, 63),
                            windows.narrow(2, motion::feature_slice::kPositions, 63));
  TokenizerLoss loss;
  loss.total = reconstruction + settings.position_loss_weight * positions + out.quantization.commit_loss +
               out.quantization.codebook_loss;
  loss.terms = {{"reconstruction", reconstruction.detach()},
                {"positions", positions.detach()},
                {"commit", out.quantization.commit_loss.detach()},
                {"codebook", out.quantization.codebook_loss.detach()}};
  loss.perplexity = out.quantization.perplexity.detach();
  return loss;
}

TokenizerStage::TokenizerStage(const RunConfig& config, const c10::Device& device)
    : settings_(config.train.tokenizer),
      device_(device),
      dataset_(data::load_dataset(config.data.root, config.data)),
      normalizer_(data::Normalizer(dataset_.statistics).with_feat_bias(config.data.feat_bias)),
      tokenizer_(config.tokenizer) {
  const data::DataOptions& options = config.data;
  for (const auto& item : data::training_items(dataset_, "train", options))
    if (item.length() >= settings_.window)
      train_windows_.push_back(to_tensor(normalizer_.normalize(data::item_features(dataset_, item))));
  if (train_windows_.empty())
    throw DataError(config.data.root + ": no training clip has train.tokenizer.window = " +
                    std::to_string(settings_.window) + " frames");
  val_items_ = data::training_items(dataset_, "val", options);
}

StepResult TokenizerStage::train_step(const Batch& batch) {
  const int64_t window = settings_.window;
  tokenizer_->quantizer->set_rank_agreement(rank_agreement(*batch.collective, batch.step_seed));
  std::vector<torch::Tensor> windows;
  for (int64_t index : batch.items) {
    const torch::Tensor& clip = train_windows_[static_cast<size_t>(index)];
    const int64_t start = torch::randint(clip.size(0) - window + 1, {1}, torch::kInt64).item<int64_t>();
    windows.push_back(clip.narrow(0, start, window));
  }
  const torch::Tensor x = torch::stack(windows).to(device_);
  TokenizerLoss loss = tokenizer_loss(tokenizer_, x, settings_);
  StepResult result;
  result.loss = loss.total;
  result.loss_terms = std::move(loss.terms);
  // Dropout may keep fewer layers: log what this batch used, layer by layer.
  const torch::Tensor& perplexity = loss.perplexity;
  for (int64_t k = 0; k < perplexity.size(0); ++k)
    result.metrics["perplexity_" + std::to_string(k)] = perplexity[k];
  result.frames = x.size(0) * window;
  return result;
}

void TokenizerStage::finish_step() { tokenizer_->quantizer->update_codebooks(); }

std::optional<Validation> TokenizerStage::validate(int64_t) {
  if (val_items_.empty()) return std::nullopt;
  Validation v;
  v.metrics = eval::reconstruction_metrics(tokenizer_, dataset_, normalizer_, val_items_, device_);
  // Select by the normalised feature error, what the decoder is trained on: the global
  // MPJPE integrates the root velocity over a clip, so its drift swings by tens of mm
  // between checkpoints of a still-improving tokenizer and picked early ones.
  v.selection_metric = "feature_l1";
  v.higher_is_better = false;
  return v;
}

}  // namespace ms::train
