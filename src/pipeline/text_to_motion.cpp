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

TextToMotion::TextToMotion(const TextToMotionOptions& o, const c10::Device& device) : TextToMotion(o, device, nullptr) {}

std::unique_ptr<TextToMotion> TextToMotion::untrained(const TextToMotionOptions& o, const c10::Device& device,
                                                      const std::vector<std::string>& captions) {
  return std::unique_ptr<TextToMotion>(new TextToMotion(o, device, &captions));
}

// `captions` null: load every stage of the run; else random weights.
TextToMotion::TextToMotion(const TextToMotionOptions& o, const c10::Device& device, const std::vector<std::string>* captions)
    : options_(o), device_(device), max_tokens_(runtime::max_target_tokens(o.models)) {
  const runtime::RunModelOptions& m = o.models;
  const bool trained = captions == nullptr;
  if (trained) {
    tokenizer_ = runtime::load_trained_tokenizer(m, device);
    normalizer_ = std::make_unique<data::Normalizer>(runtime::load_run_normalizer(m));
  } else {
    tokenizer_ = model::Tokenizer(m.tokenizer);
    tokenizer_->to(device);
    tokenizer_->eval();
    normalizer_ = std::make_unique<data::Normalizer>(Eigen::VectorXf::Zero(motion::kFeatureDim),
                                                     Eigen::VectorXf::Ones(motion::kFeatureDim));
  }
  std::shared_ptr<text::TextEncoder> frozen;
  const auto encoder = [&] {
    if (trained) return runtime::stage_text_encoder(m, frozen, device);
    auto e = runtime::create_text_encoder(m, *captions, device);
    e->model->eval();
    return e;
  };
  const auto prepare = [&](const std::string& stage, std::shared_ptr<torch::nn::Module> module, text::TextEncoder& text) {
    if (trained) return runtime::load_trained_stage(m, stage, module, text, device);
    module->to(device);
    module->eval();
  };
  mask_text_ = encoder();
  mask_ = model::MaskTransformer(runtime::mask_options(m, *mask_text_));
  prepare("mask", mask_.ptr(), *mask_text_);
  residual_text_ = trained || m.text.trainable ? encoder() : mask_text_;  // frozen encoders are shared
  residual_ = model::ResidualTransformer(runtime::residual_options(m, *residual_text_));
  prepare("residual", residual_.ptr(), *residual_text_);
  if (!trained) {
    length_text_ = mask_text_;
    length_ = model::LengthEstimator(runtime::length_options(m, *length_text_));
    prepare("length", length_.ptr(), *length_text_);
  }
  store_weights_for_inference();
}

void TextToMotion::store_weights_for_inference() {
  const std::vector<torch::nn::Module*> models = {
      tokenizer_.get(), mask_text_->model.get(), residual_text_->model.get(), mask_.get(), residual_.get(),
      length_ ? length_.get() : nullptr, length_text_ ? length_text_->model.get() : nullptr};
  for (torch::nn::Module* m : models)
    if (m) model::store_matmul_weights_for_inference(*m, options_.precision);
}

int64_t TextToMotion::tokens_for(double seconds) const {
  return std::clamp<int64_t>(std::llround(seconds * fps() / static_cast<double>(frames_per_token())), 2, max_tokens_);
}

torch::Tensor TextToMotion::estimate_tokens(const std::vector<std::string>& captions) {
  torch::InferenceMode inference;
  const model::PrecisionScope precision = precision_scope();
  if (!length_) {
    std::shared_ptr<text::TextEncoder> frozen = options_.models.text.trainable ? nullptr : mask_text_;
    // Kept only once loaded: a run without a length estimator stays without one.
    auto text = runtime::stage_text_encoder(options_.models, frozen, device_);
    model::LengthEstimator length(runtime::length_options(options_.models, *text));
    runtime::load_trained_stage(options_.models, "length", length.ptr(), *text, device_);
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
  const torch::Tensor base = model::decode_base_layer(mask_, mask_context, memory_codes.select(1, 0), lengths, options_.generate);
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
  codes = model::decode_residual_layers(residual_, residual_context, codes, tokens, options_.generate);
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
