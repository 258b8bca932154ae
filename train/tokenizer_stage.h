// The tokenizer training stage (paper §3.1): random windows of normalised features,
// SmoothL1 reconstruction (+ extra weight on the root-relative positions), commitment
// and codebook losses, optional double-round training; validation by feature error and
// MPJPE of the recovered joints (eval/reconstruction.h).
#pragma once
#include <torch/torch.h>

#include <map>
#include <memory>

#include "train/run_config.h"
#include "src/data/dataset.h"
#include "src/data/normalization.h"
#include "src/model/vq/tokenizer.h"
#include "train/stage.h"

namespace ms::train {

// The tokenizer's training loss on a batch of normalised windows (B, window, D): SmoothL1
// reconstruction, plus position_loss_weight × SmoothL1 on the root-relative positions,
// plus the commitment and codebook losses; double round when configured. The stage and
// `bench tokenizer` both use this one function.
struct TokenizerLoss {
  torch::Tensor total;
  std::map<std::string, torch::Tensor> terms;  // detached
  torch::Tensor perplexity;                    // (active layers,) detached
};
TokenizerLoss tokenizer_loss(model::Tokenizer& tokenizer, const torch::Tensor& windows,
                             const train::TokenizerTrainingOptions& settings);

class TokenizerStage : public Stage {
 public:
  TokenizerStage(const RunConfig& config, const c10::Device& device);

  NamedModules modules() override { return {{"tokenizer", tokenizer_.ptr()}}; }
  int64_t num_train_items() const override { return static_cast<int64_t>(train_windows_.size()); }
  StepResult train_step(const Batch& batch) override;
  // The EMA codebook update from all micro-batches of all ranks.
  void finish_step() override;
  std::optional<Validation> validate(int64_t step) override;

  model::Tokenizer& tokenizer() { return tokenizer_; }

 private:
  train::TokenizerTrainingOptions settings_;
  c10::Device device_;
  data::MotionDataset dataset_;
  data::Normalizer normalizer_;
  std::vector<torch::Tensor> train_windows_;  // normalised (T, D) items of >= window frames
  std::vector<data::TrainingItem> val_items_;
  model::Tokenizer tokenizer_{nullptr};
};

}  // namespace ms::train
