#include "train/evaluator_stage.h"

#include <algorithm>

#include "eval/metrics.h"
#include "src/data/packed.h"
#include "src/util/error.h"

namespace ms::train {

namespace fs = std::filesystem;

constexpr int64_t kValidationSeed = 77;

namespace {

std::vector<std::vector<std::string>> token_lists(const std::vector<data::TrainingItem>& items) {
  std::vector<std::vector<std::string>> all;
  for (const auto& item : items)
    for (const auto& caption : item.captions) all.push_back(caption.tokens);
  return all;
}

}  // namespace

EvaluatorStage::EvaluatorStage(const RunConfig& config, const c10::Device& device)
    : config_(config), device_(device), dataset_(data::load_dataset(config.data.root, config.data)) {
  const data::DataOptions& options = config.data;
  train_items_ = data::training_items(dataset_, "train", options);
  val_items_ = data::training_items(dataset_, "val", options);
  if (train_items_.empty() || val_items_.size() < 3)
    throw DataError(config.data.root + ": the evaluator needs training items and at least 3 val items");
  evaluator_ = std::make_unique<eval::TextMotionEvaluator>(
      eval::TextMotionEvaluator::create(config.evaluator, config.data.max_frames, dataset_.statistics,
                                        token_lists(train_items_), fs::path(config.run_dir) / "evaluator"));
  evaluator_->model->to(device);
}

StepResult EvaluatorStage::train_step(const Batch& batch) {
  const auto uniform = [](int64_t n) { return torch::randint(n, {1}, torch::kInt64).item<int64_t>(); };
  std::vector<std::vector<std::string>> tokens;
  std::vector<motion::FeatureMatrix> motions;
  int64_t frames = 0;
  for (int64_t index : batch.items) {
    const data::TrainingItem& item = train_items_[static_cast<size_t>(index)];
    tokens.push_back(item.captions[static_cast<size_t>(uniform(static_cast<int64_t>(item.captions.size())))].tokens);
    const motion::FeatureMatrix features = data::item_features(dataset_, item);
    const int64_t available = std::min<int64_t>(features.rows(), config_.data.max_frames);
    int64_t length = available / eval::kUnitLength * eval::kUnitLength;
    if (length > eval::kUnitLength && uniform(3) == 0) length -= eval::kUnitLength;  // T2M's 'double' coin: one unit shorter
    motions.push_back(features.middleRows(uniform(features.rows() - length + 1), length));
    frames += length;
  }
  const auto text = evaluator_->text_batch(tokens);
  const auto motion = evaluator_->motion_batch(motions);
  const torch::Tensor t = evaluator_->model->text_embedding(text.word_ids, text.pos_ids, text.lengths);
  const torch::Tensor m = evaluator_->model->motion_embedding(motion.features, motion.lengths);
  const int64_t b = t.size(0);
  const torch::Tensor loss = eval::matching_loss(t, m, b > 1 ? 1 + uniform(b - 1) : 0);
  StepResult result;
  result.loss = loss;
  result.loss_terms = {{"matching", loss.detach()}};
  result.metrics = {{"matched_distance", (t - m).norm(2, 1).mean().detach()}};
  result.frames = frames;
  return result;
}

std::optional<Validation> EvaluatorStage::validate(int64_t) {
  torch::manual_seed(kValidationSeed);
  std::vector<std::vector<std::string>> tokens;
  std::vector<motion::FeatureMatrix> motions;
  for (const auto& item : val_items_) {
    tokens.push_back(item.captions[static_cast<size_t>(
        torch::randint(static_cast<int64_t>(item.captions.size()), {1}, torch::kInt64).item<int64_t>())].tokens);
    const motion::FeatureMatrix features = data::item_features(dataset_, item);
    motions.push_back(features.topRows(std::min<int64_t>(features.rows(), config_.data.max_frames)));
  }
  const int64_t batch = config_.eval.batch_size;
  const bool full_batches = static_cast<int64_t>(tokens.size()) >= batch;
  const eval::RPrecision r = eval::r_precision(evaluator_->embed_texts(tokens), evaluator_->embed_motions(motions),
                                   static_cast<int>(full_batches ? batch : static_cast<int64_t>(tokens.size())), 3);
  return Validation{{{"r_precision_top1", r.top_k[0]},
                            {"r_precision_top2", r.top_k[1]},
                            {"r_precision_top3", r.top_k[2]},
                            {"mm_dist", r.mm_dist}},
                           "r_precision_top1",
                           true};
}

}  // namespace ms::train
