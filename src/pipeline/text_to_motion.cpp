#include "src/pipeline/text_to_motion.h"

#include <algorithm>
#include <chrono>
#include <cmath>

#include "src/model/inference_weights.h"
#include "src/motion/eigen_torch.h"
#include "src/runtime/model_factory.h"
#include "src/runtime/trained_run.h"
#include "src/util/error.h"
#include "src/util/stopwatch.h"

namespace ms::pipeline {

TextToMotion::TextToMotion(const config::Config& c, const c10::Device& device) : TextToMotion(c, device, nullptr) {}

std::unique_ptr<TextToMotion> TextToMotion::untrained(const config::Config& c, const c10::Device& device,
                                                      const std::vector<std::string>& captions) {
  return std::unique_ptr<TextToMotion>(new TextToMotion(c, device, &captions));
}

// `captions` null: load every stage of the run; else random weights.
TextToMotion::TextToMotion(const config::Config& c, const c10::Device& device, const std::vector<std::string>* captions)
    : config_(c), device_(device), max_tokens_(runtime::max_target_tokens(c)) {
  const bool trained = captions == nullptr;
  if (trained) {
    tokenizer_ = runtime::load_trained_tokenizer(c, device);
    normalizer_ = std::make_unique<data::Normalizer>(runtime::load_run_normalizer(c));
  } else {
    tokenizer_ = model::Tokenizer(runtime::tokenizer_options(c));
    tokenizer_->to(device);
    tokenizer_->eval();
    normalizer_ = std::make_unique<data::Normalizer>(Eigen::VectorXf::Zero(motion::kFeatureDim),
                                                     Eigen::VectorXf::Ones(motion::kFeatureDim));
  }
  std::shared_ptr<text::TextEncoder> frozen;
  const auto encoder = [&] {
    if (trained) return runtime::stage_text_encoder(c, frozen, device);
    auto e = runtime::create_text_encoder(c, *captions, device);
    e->model->eval();
    return e;
  };
  const auto prepare = [&](const std::string& stage, std::shared_ptr<torch::nn::Module> module, text::TextEncoder& text) {
    if (trained) return runtime::load_trained_stage(c, stage, module, text, device);
    module->to(device);
    module->eval();
  };
  mask_text_ = encoder();
  mask_ = model::MaskTransformer(runtime::mask_options(c, *mask_text_));
  prepare("mask", mask_.ptr(), *mask_text_);
  residual_text_ = trained || c.text.trainable ? encoder() : mask_text_;  // frozen encoders are shared
  residual_ = model::ResidualTransformer(runtime::residual_options(c, *residual_text_));
  prepare("residual", residual_.ptr(), *residual_text_);
  if (!trained) {
    length_text_ = mask_text_;
    length_ = model::LengthEstimator(runtime::length_options(c, *length_text_));
    prepare("length", length_.ptr(), *length_text_);
  }
  store_weights_for_inference();
}

void TextToMotion::store_weights_for_inference() {
  const std::vector<torch::nn::Module*> models = {
      tokenizer_.get(), mask_text_->model.get(), residual_text_->model.get(), mask_.get(), residual_.get(),
      length_ ? length_.get() : nullptr, length_text_ ? length_text_->model.get() : nullptr};
  for (torch::nn::Module* m : models)
    if (m) model::store_matmul_weights_for_inference(*m, config_.precision);
}

int64_t TextToMotion::tokens_for(double seconds) const {
  return std::clamp<int64_t>(std::llround(seconds * fps() / static_cast<double>(frames_per_token())), 2, max_tokens_);
}

torch::Tensor TextToMotion::estimate_tokens(const std::vector<std::string>& captions) {
  torch::InferenceMode inference;
  const model::PrecisionScope precision = precision_scope();
  if (!length_) {
    std::shared_ptr<text::TextEncoder> frozen = config_.text.trainable ? nullptr : mask_text_;
    // Kept only once loaded: a run without a length estimator stays without one.
    auto text = runtime::stage_text_encoder(config_, frozen, device_);
    model::LengthEstimator length(runtime::length_options(config_, *text));
    runtime::load_trained_stage(config_, "length", length.ptr(), *text, device_);
    length_text_ = std::move(text);
    length_ = std::move(length);
    store_weights_for_inference();
  }
  const torch::Tensor probs = torch::softmax(model::at_least_float32(length_(length_text_->encode(captions).pooled)), -1);
  return torch::multinomial(probs, 1).squeeze(1).clamp_min(2);
}

torch::Tensor TextToMotion::generate_codes(const std::vector<std::string>& captions, const torch::Tensor& target_tokens,
                                           const torch::Tensor& memory, CodeTiming* timing) {
  auto lap = std::chrono::steady_clock::now();
  const auto take_lap = [&](double CodeTiming::*part) {
    if (!timing) return;
    timing->*part += seconds_since(lap);
    lap = std::chrono::steady_clock::now();
  };
  torch::InferenceMode inference;
  const model::PrecisionScope precision = precision_scope();
  const int64_t b = static_cast<int64_t>(captions.size()), q = tokenizer_->options.quantizer().num_quantizers();
  const torch::Tensor lengths = target_tokens.to(device_, torch::kInt64);
  const torch::Tensor memory_codes =
      memory.defined() ? memory.to(device_, torch::kInt64) : torch::zeros({b, q, 0}, lengths.options());
  const int64_t m = memory_codes.size(2);

  const text::TextFeatures mask_text = mask_text_->encode(captions);
  const model::TextContext mask_context = model::guidance_context(mask_->backbone, mask_text);
  take_lap(&CodeTiming::text_s);
  const torch::Tensor base = model::decode_base_layer(mask_, mask_context, memory_codes.select(1, 0), lengths, config_.generate);
  take_lap(&CodeTiming::base_layer_s);

  // The residual transformer sees memory + target padded to its own R, not the mask
  // transformer's padding: its size depends on its own options only, so a variant with
  // another mask R shares it.
  const model::TokenLayout tokens = model::TokenLayout::of(torch::full({b}, m, lengths.options()), lengths,
                                                          residual_->options.backbone().compression());
  const int64_t length = tokens.length();
  const int64_t copied = std::min(length, base.size(1));
  torch::Tensor codes = torch::zeros({b, q, length}, lengths.options());
  codes.narrow(2, 0, m).copy_(memory_codes);
  const torch::Tensor first_layer = base.narrow(1, 0, copied);
  codes.select(1, 0).narrow(1, 0, copied).copy_(first_layer.masked_fill(first_layer.ge(mask_->options.codebook_size()), 0));
  const text::TextFeatures residual_text = residual_text_.get() == mask_text_.get() ? mask_text : residual_text_->encode(captions);
  const model::TextContext residual_context = model::guidance_context(residual_->backbone, residual_text);
  take_lap(&CodeTiming::text_s);
  codes = model::decode_residual_layers(residual_, residual_context, codes, tokens, config_.generate);
  codes = codes.masked_fill(tokens.padding.unsqueeze(1), 0);
  take_lap(&CodeTiming::residual_layers_s);
  return codes;
}

std::vector<motion::FeatureMatrix> TextToMotion::generate(const std::vector<std::string>& captions,
                                                          const torch::Tensor& target_tokens) {
  const torch::Tensor codes = generate_codes(captions, target_tokens);
  const torch::Tensor lengths = target_tokens.to(torch::kCPU, torch::kInt64);
  std::vector<motion::FeatureMatrix> motions;
  for (int64_t b = 0; b < codes.size(0); ++b) motions.push_back(decode(codes[b].narrow(1, 0, lengths[b].item<int64_t>())));
  return motions;
}

motion::FeatureMatrix TextToMotion::decode(const torch::Tensor& codes) {
  torch::InferenceMode inference;
  const model::PrecisionScope precision = precision_scope();
  const torch::Tensor features = tokenizer_->detokenize(codes.unsqueeze(0).to(device_))[0];
  return normalizer_->denormalize(to_feature_matrix(features));
}

}  // namespace ms::pipeline
