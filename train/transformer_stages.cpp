#include "train/transformer_stages.h"

#include "src/model/transformer/decoding.h"
#include "src/runtime/model_factory.h"
#include "src/util/error.h"

namespace ms::train {

namespace fs = std::filesystem;

namespace {

constexpr int64_t kValidationSeed = 20240229;  // fixed draws: validations are comparable across steps

}  // namespace

std::shared_ptr<text::TextEncoder> make_text_encoder(const RunConfig& c, const TokenDataset& train,
                                                     const TokenDataset& val, const c10::Device& device) {
  const fs::path artifacts = fs::path(c.run_dir) / "text";
  auto encoder = runtime::create_text_encoder(run_models(c), train.captions(), device);
  if (!encoder->trainable() && c.text.cache) {
    std::vector<std::string> captions = train.captions();
    const std::vector<std::string> more = val.captions();
    captions.insert(captions.end(), more.begin(), more.end());
    encoder->attach_cache(artifacts / "features.h5", captions);
  }
  return encoder;
}

// ------------------------------------------------------------------------------ TokenStage

TokenStage::TokenStage(const RunConfig& config, const c10::Device& device, int64_t compression,
                       double memory_prob)
    : config_(config),
      device_(device),
      train_(load_token_dataset(config, "train", device)),
      val_(load_token_dataset(config, "val", device)),
      text_(make_text_encoder(config, train_, val_, device)) {
  batch_options_.memory_prob = memory_prob;
  batch_options_.memory_tokens = config.generate.memory_tokens;
  batch_options_.compression = compression;
  batch_options_.max_target_tokens = runtime::max_target_tokens(run_models(config));
}

NamedModules TokenStage::with_text(const std::string& name, std::shared_ptr<torch::nn::Module> module) {
  NamedModules modules = {{name, std::move(module)}};
  if (text_->trainable()) modules.emplace_back("text", text_->model.ptr());
  return modules;
}

TokenBatch TokenStage::batch(const TokenDataset& data, const std::vector<int64_t>& items, bool with_memory) {
  BatchOptions options = batch_options_;
  if (!with_memory) options.memory_prob = 0;
  TokenBatch b = make_batch(data, items, options);
  b.codes = b.codes.to(device_);
  b.layout = b.layout.to(device_);
  return b;
}

std::pair<double, double> TokenStage::validation_means(int64_t batch_size, const Evaluate& evaluate) {
  torch::manual_seed(kValidationSeed);
  const int64_t n = static_cast<int64_t>(val_.items.size());
  double loss = 0, accuracy = 0, batches = 0;
  for (int64_t first = 0; first < n; first += batch_size, ++batches) {
    std::vector<int64_t> items;
    for (int64_t i = first; i < std::min(n, first + batch_size); ++i) items.push_back(i);
    auto [l, a] = evaluate(items);
    loss += l.item<double>();
    accuracy += a.item<double>();
  }
  return {loss / batches, accuracy / batches};
}

StepResult TokenStage::step_result(const torch::Tensor& loss, const torch::Tensor& accuracy,
                                   const std::string& accuracy_name) {
  StepResult result;
  result.loss = loss;
  result.loss_terms = {{"cross_entropy", loss.detach()}};
  result.metrics = {{accuracy_name, accuracy.detach()}};
  return result;
}

model::TextContext TokenStage::condition(model::ConditionedTransformer& backbone,
                                         const std::vector<std::string>& captions, double drop_prob) {
  torch::Tensor drop;
  if (drop_prob > 0)
    drop = torch::rand({static_cast<int64_t>(captions.size())}, torch::TensorOptions().device(device_)).lt(drop_prob);
  return backbone->encode_text(text_->encode(captions), drop);
}

std::pair<torch::Tensor, torch::Tensor> TokenStage::classification(const torch::Tensor& logits,
                                                                   const torch::Tensor& truth) {
  return {torch::cross_entropy_loss(logits, truth), logits.argmax(-1).eq(truth).to(torch::kFloat).mean()};
}

// --------------------------------------------------------------------------- MaskStage

MaskStage::MaskStage(const RunConfig& config, const c10::Device& device)
    : TokenStage(config, device, config.mask.backbone().compression(), config.train.mask.memory_prob),
      model_(runtime::mask_options(run_models(config), *text_)) {
  model_->to(device);
}

std::pair<torch::Tensor, torch::Tensor> MaskStage::loss_and_accuracy(const TokenBatch& b, bool drop_condition) {
  const auto& o = model_->options;
  const torch::Tensor ids = b.codes.select(1, 0).masked_fill(b.layout.padding, o.pad_id());
  const model::MaskedTokens corrupted = model::corrupt_for_training(ids, b.layout.target, o.codebook_size(), o.mask_id());
  const model::TextContext text =
      condition(model_->backbone, b.captions, drop_condition ? config_.mask.condition_drop() : 0.0);
  const torch::Tensor logits = model_(corrupted.input, b.layout.memory_lengths, text);
  return classification(logits.index({corrupted.loss_mask}), ids.index({corrupted.loss_mask}));
}

StepResult MaskStage::train_step(const Batch& batch) {
  auto [loss, accuracy] = loss_and_accuracy(this->batch(train_, batch.items, true), true);
  return step_result(loss, accuracy, "masked_accuracy");
}

std::optional<Validation> MaskStage::validate(int64_t) {
  auto [loss, accuracy] = validation_means(config_.train.mask.batch_size, [&](const std::vector<int64_t>& items) {
    return loss_and_accuracy(batch(val_, items, true), false);
  });
  return Validation{{{"val_loss", loss}, {"val_masked_accuracy", accuracy}}, "val_masked_accuracy", true};
}

// ----------------------------------------------------------------------- ResidualStage

ResidualStage::ResidualStage(const RunConfig& config, const c10::Device& device)
    : TokenStage(config, device, config.residual.backbone().compression(), config.train.residual.memory_prob),
      model_(runtime::residual_options(run_models(config), *text_)) {
  model_->to(device);
}

std::pair<torch::Tensor, torch::Tensor> ResidualStage::loss_and_accuracy(const TokenBatch& b, bool drop_condition) {
  const int64_t n = b.codes.size(0), q = b.codes.size(1);
  const auto long_options = torch::TensorOptions().dtype(torch::kInt64).device(device_);
  const torch::Tensor layers = torch::randint(1, q, {n}, long_options);  // one random layer per sample
  const model::TextContext text =
      condition(model_->backbone, b.captions, drop_condition ? config_.residual.condition_drop() : 0.0);
  const torch::Tensor logits = model_(b.codes, layers, b.layout.memory_lengths, b.layout.padding, text);
  const torch::Tensor truth = b.codes.index({torch::arange(n, long_options), layers});  // (B, L)
  return classification(logits.index({b.layout.target}), truth.index({b.layout.target}));
}

StepResult ResidualStage::train_step(const Batch& batch) {
  auto [loss, accuracy] = loss_and_accuracy(this->batch(train_, batch.items, true), true);
  return step_result(loss, accuracy, "token_accuracy");
}

std::optional<Validation> ResidualStage::validate(int64_t) {
  auto [loss, accuracy] = validation_means(config_.train.residual.batch_size, [&](const std::vector<int64_t>& items) {
    return loss_and_accuracy(batch(val_, items, true), false);
  });
  return Validation{{{"val_loss", loss}, {"val_token_accuracy", accuracy}}, "val_token_accuracy", true};
}

// ------------------------------------------------------------------------- LengthStage

LengthStage::LengthStage(const RunConfig& config, const c10::Device& device)
    : TokenStage(config, device, 1, 0.0), model_(runtime::length_options(run_models(config), *text_)) {
  model_->to(device);
}

std::pair<torch::Tensor, torch::Tensor> LengthStage::loss_and_accuracy(const TokenBatch& b) {
  const torch::Tensor tokens = b.layout.target.sum(1).clamp_max(model_->options.max_tokens());
  return classification(model_(text_->encode(b.captions).pooled), tokens);
}

StepResult LengthStage::train_step(const Batch& batch) {
  auto [loss, accuracy] = loss_and_accuracy(this->batch(train_, batch.items, false));
  return step_result(loss, accuracy, "accuracy");
}

std::optional<Validation> LengthStage::validate(int64_t) {
  auto [loss, accuracy] = validation_means(config_.train.length.batch_size, [&](const std::vector<int64_t>& items) {
    return loss_and_accuracy(batch(val_, items, false));
  });
  return Validation{{{"val_loss", loss}, {"val_accuracy", accuracy}}, "val_loss", false};
}

}  // namespace ms::train
