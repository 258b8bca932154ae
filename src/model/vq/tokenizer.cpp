#include "src/model/vq/tokenizer.h"

#include <string>

#include "src/model/nn/backend.h"
#include "src/util/error.h"

namespace ms::model {

void TokenizerOptions::validate() const {
  auto require = [](bool ok, const std::string& what) {
    if (!ok) throw UsageError("tokenizer option " + what);
  };
  const MotionConvOptions& c = conv_;
  const ResidualVQOptions& q = quantizer_;
  require(c.input_dim() > 0, "input_dim must be positive");
  require(c.width() > 0, "width must be positive");
  require(c.down_t() >= 0, "down_t must be >= 0");
  require(c.stride() > 0, "stride must be positive");
  require(c.depth() > 0, "depth must be positive");
  require(c.dilation_growth() > 0, "dilation_growth must be positive");
  require(c.code_dim() > 0, "code_dim must be positive");
  require(q.num_quantizers() > 0, "num_quantizers must be positive");
  require(q.codebook_size() > 1, "codebook_size must be at least 2");
  require(q.ema_decay() >= 0.0 && q.ema_decay() < 1.0, "ema_decay must be in [0, 1)");
  require(q.laplace_epsilon() >= 0.0, "laplace_epsilon must be >= 0");
  require(q.dead_code_threshold() >= 0.0, "dead_code_threshold must be >= 0");
  require(q.commitment_weight() >= 0.0, "commitment_weight must be >= 0");
  require(q.quantizer_dropout_prob() >= 0.0 && q.quantizer_dropout_prob() <= 1.0,
          "quantizer_dropout_prob must be in [0, 1]");
  require(q.code_mask_fraction() >= 0.0 && q.code_mask_fraction() <= 1.0, "code_mask_fraction must be in [0, 1]");
}

TokenizerImpl::TokenizerImpl(TokenizerOptions options_) : options(std::move(options_)) { reset(); }

void TokenizerImpl::reset() {
  options.validate();
  encoder = register_module("encoder", MotionEncoder(options.conv()));
  quantizer = register_module("quantizer", ResidualVQ(options.rvq_options()));
  decoder = register_module("decoder", MotionDecoder(options.conv()));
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
  const torch::Tensor latents = quantizer->dequantize(indices);
  // A streamed chunk's convolutions are products of a few frames' taps.
  torch::Tensor frames;
  backend().run_span(latents, latents.size(0) * latents.size(1) * options.frames_per_token(),
                   [&] { frames = decoder->stream(latents, state); });
  return frames;
}

}  // namespace ms::model
