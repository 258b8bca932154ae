// The stages that learn on motion tokens (paper §3.2-3.3): the mask transformer (base RVQ
// layer), the residual transformer (layers 1..Q-1) and the length estimator. Each reads
// the cached token dataset of the trained tokenizer (token_dataset.h) and a text encoder
// (src/text); a trainable small text encoder is trained with, and saved in, each stage.
#pragma once
#include <torch/torch.h>

#include <functional>
#include <memory>
#include <utility>

#include "train/run_config.h"
#include "src/model/transformer/length_estimator.h"
#include "src/model/transformer/mask_transformer.h"
#include "src/model/transformer/residual_transformer.h"
#include "src/text/text_encoder.h"
#include "train/stage.h"
#include "train/token_dataset.h"

namespace ms::train {

// The text encoder of a run (RUN_DIR/text), its cache attached when frozen and enabled.
std::shared_ptr<text::TextEncoder> make_text_encoder(const RunConfig& config, const TokenDataset& train,
                                                     const TokenDataset& val, const c10::Device& device);

// What the three stages share: data, text encoder, batching.
class TokenStage : public Stage {
 public:
  TokenStage(const RunConfig& config, const c10::Device& device, int64_t compression, double memory_prob);
  int64_t num_train_items() const override { return static_cast<int64_t>(train_.items.size()); }

 protected:
  // The stage's module, plus the text encoder when it is trained.
  NamedModules with_text(const std::string& name, std::shared_ptr<torch::nn::Module> module);
  TokenBatch batch(const TokenDataset& data, const std::vector<int64_t>& items, bool with_memory);
  // Mean loss and accuracy of `evaluate` over the val split in batches, with the same
  // random draws every time (the default generator is reseeded here; the trainer
  // restores the training RNG after validate()).
  using Evaluate = std::function<std::pair<torch::Tensor, torch::Tensor>(const std::vector<int64_t>&)>;
  std::pair<double, double> validation_means(int64_t batch_size, const Evaluate& evaluate);
  static StepResult step_result(const torch::Tensor& loss, const torch::Tensor& accuracy,
                                const std::string& accuracy_name);
  // The text a transformer conditions on; in training (`drop_prob` > 0) each sample loses
  // its text with that probability (classifier-free guidance).
  model::TextContext condition(model::ConditionedTransformer& backbone, const std::vector<std::string>& captions,
                               double drop_prob);
  // Cross-entropy and accuracy of `logits` (N, K) against `truth` (N).
  static std::pair<torch::Tensor, torch::Tensor> classification(const torch::Tensor& logits, const torch::Tensor& truth);

  RunConfig config_;
  c10::Device device_;
  TokenDataset train_, val_;
  std::shared_ptr<text::TextEncoder> text_;
  BatchOptions batch_options_;
};

class MaskStage : public TokenStage {
 public:
  MaskStage(const RunConfig& config, const c10::Device& device);
  NamedModules modules() override { return with_text("mask", model_.ptr()); }
  StepResult train_step(const Batch& batch) override;
  std::optional<Validation> validate(int64_t step) override;

 private:
  // Loss and accuracy on the masked positions of one batch.
  std::pair<torch::Tensor, torch::Tensor> loss_and_accuracy(const TokenBatch& batch, bool drop_condition);
  model::MaskTransformer model_{nullptr};
};

class ResidualStage : public TokenStage {
 public:
  ResidualStage(const RunConfig& config, const c10::Device& device);
  NamedModules modules() override { return with_text("residual", model_.ptr()); }
  StepResult train_step(const Batch& batch) override;
  std::optional<Validation> validate(int64_t step) override;

 private:
  std::pair<torch::Tensor, torch::Tensor> loss_and_accuracy(const TokenBatch& batch, bool drop_condition);
  model::ResidualTransformer model_{nullptr};
};

class LengthStage : public TokenStage {
 public:
  LengthStage(const RunConfig& config, const c10::Device& device);
  NamedModules modules() override { return with_text("length", model_.ptr()); }
  StepResult train_step(const Batch& batch) override;
  std::optional<Validation> validate(int64_t step) override;

 private:
  std::pair<torch::Tensor, torch::Tensor> loss_and_accuracy(const TokenBatch& batch);
  model::LengthEstimator model_{nullptr};
};

}  // namespace ms::train
