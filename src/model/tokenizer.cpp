#include "src/model/tokenizer.h"

#include <string>

#include "src/util/error.h"

namespace ms::model {

MotionConvOptions TokenizerOptions::conv_options() const {
  return MotionConvOptions()
      .input_dim(input_dim_)
      .width(width_)
      .code_dim(code_dim_)
      .down_t(down_t_)
      .stride(stride_)
      .depth(depth_)
      .dilation_growth(dilation_growth_);
}

ResidualVQOptions TokenizerOptions::rvq_options() const {
  return ResidualVQOptions(code_dim_, num_quantizers_, codebook_size_)
      .codebook_mode(codebook_mode_)
      .ema_decay(ema_decay_)
      .laplace_epsilon(laplace_epsilon_)
      .dead_code_threshold(dead_code_threshold_)
      .commitment_weight(commitment_weight_)
      .quantizer_dropout_prob(quantizer_dropout_prob_)
      .code_mask_fraction(code_mask_fraction_);
}

void TokenizerOptions::validate() const {
  auto require = [](bool ok, const std::string& what) {
    if (!ok) throw UsageError("tokenizer option " + what);
  };
  require(input_dim_ > 0, "input_dim must be positive");
  require(width_ > 0, "width must be positive");
  require(down_t_ >= 0, "down_t must be >= 0");
  require(stride_ > 0, "stride must be positive");
  require(depth_ > 0, "depth must be positive");
  require(dilation_growth_ > 0, "dilation_growth must be positive");
  require(code_dim_ > 0, "code_dim must be positive");
  require(num_quantizers_ > 0, "num_quantizers must be positive");
  require(codebook_size_ > 1, "codebook_size must be at least 2");
  require(ema_decay_ >= 0.0 && ema_decay_ < 1.0, "ema_decay must be in [0, 1)");
  require(laplace_epsilon_ >= 0.0, "laplace_epsilon must be >= 0");
  require(dead_code_threshold_ >= 0.0, "dead_code_threshold must be >= 0");
  require(commitment_weight_ >= 0.0, "commitment_weight must be >= 0");
  require(quantizer_dropout_prob_ >= 0.0 && quantizer_dropout_prob_ <= 1.0, "quantizer_dropout_prob must be in [0, 1]");
  require(code_mask_fraction_ >= 0.0 && code_mask_fraction_ <= 1.0, "code_mask_fraction must be in [0, 1]");
}

TokenizerImpl::TokenizerImpl(TokenizerOptions options_) : options(std::move(options_)) { reset(); }

void TokenizerImpl::reset() {
  options.validate();
  encoder = register_module("encoder", MotionEncoder(options.conv_options()));
  quantizer = register_module("quantizer", ResidualVQ(options.rvq_options()));
  decoder = register_module("decoder", MotionDecoder(options.conv_options()));
}

TokenizerOutput TokenizerImpl::quantize_and_decode(const torch::Tensor& latents) {
  TokenizerOutput out;
  out.latents = latents;
  out.quantization = quantizer->forward(latents);
  out.reconstruction = decoder->forward(out.quantization.quantized);
  return out;
}

TokenizerOutput TokenizerImpl::forward(const torch::Tensor& features) {
  const int64_t frames = features.size(1), per_token = options.frames_per_token();
  if (frames == 0 || frames % per_token != 0)
    throw UsageError("tokenizer training windows must be a positive multiple of " + std::to_string(per_token) +
                     " frames, got " + std::to_string(frames));
  return quantize_and_decode(encoder->forward(features));
}

TokenizerOutput TokenizerImpl::forward_double_round(const torch::Tensor& window, int64_t split) {
  const int64_t frames = window.size(1), per_token = options.frames_per_token();
  if (frames % per_token != 0 || split <= 0 || split >= frames || split % per_token != 0)
    throw UsageError("double-round split " + std::to_string(split) + " of a " + std::to_string(frames) +
                     "-frame window must be a multiple of " + std::to_string(per_token) + " strictly inside it");
  // Two whole-sequence encoder passes = two fresh encoder states.
  const torch::Tensor head = encoder->forward(window.narrow(1, 0, split));
  const torch::Tensor tail = encoder->forward(window.narrow(1, split, frames - split));
  // The decoder continuing from its head state is, by construction of the streaming
  // convs, the same as decoding head and tail latents as one sequence (asserted by
  // TokenizerDoubleRound.MatchesRoundsRunWithExplicitStates); one quantiser pass also
  // gives one EMA update, one dropout draw and one masking draw per batch.
  return quantize_and_decode(torch::cat({head, tail}, 1));
}

int64_t TokenizerImpl::sample_split(int64_t frames) const {
  const int64_t tokens = frames / options.frames_per_token();
  if (tokens < 2) throw UsageError("a double-round window needs at least 2 tokens, got " + std::to_string(frames) + " frames");
  return options.frames_per_token() * (1 + torch::randint(tokens - 1, {1}).item<int64_t>());
}

torch::Tensor TokenizerImpl::tokenize(const torch::Tensor& features) {
  torch::NoGradGuard no_grad;
  return quantizer->quantize(encoder->forward(features));
}

torch::Tensor TokenizerImpl::detokenize(const torch::Tensor& indices) {
  return decoder->forward(quantizer->dequantize(indices));
}

torch::Tensor TokenizerImpl::tokenize_stream(const torch::Tensor& chunk, EncoderState& state) {
  torch::NoGradGuard no_grad;
  return quantizer->quantize(encoder->stream(chunk, state));
}

torch::Tensor TokenizerImpl::detokenize_stream(const torch::Tensor& indices, DecoderState& state) {
  return decoder->stream(quantizer->dequantize(indices), state);
}

}  // namespace ms::model
