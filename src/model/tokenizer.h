// The causal RVQ-VAE motion tokenizer (DESIGN §2, paper §3.1): encoder -> residual VQ ->
// decoder, every conv causal, 4 frames per token. Features are time-major (B, T, D) and
// already normalised; token indices are (B, num_quantizers, T / 4), int64.
#pragma once
#include <torch/torch.h>

#include <cstdint>

#include "src/model/motion_conv_options.h"
#include "src/model/motion_decoder.h"
#include "src/model/motion_encoder.h"
#include "src/model/rvq.h"

namespace ms::model {

// Defaults: the paper's HumanML3D configuration.
struct TokenizerOptions {
  TORCH_ARG(int64_t, input_dim) = 263;
  TORCH_ARG(int64_t, width) = 512;
  TORCH_ARG(int64_t, down_t) = 2;
  TORCH_ARG(int64_t, stride) = 2;
  TORCH_ARG(int64_t, depth) = 3;
  TORCH_ARG(int64_t, dilation_growth) = 3;
  TORCH_ARG(int64_t, code_dim) = 8;
  TORCH_ARG(int64_t, num_quantizers) = 6;
  TORCH_ARG(int64_t, codebook_size) = 1024;
  TORCH_ARG(CodebookMode, codebook_mode) = CodebookMode::kEma;
  TORCH_ARG(double, ema_decay) = 0.99;
  TORCH_ARG(double, laplace_epsilon) = 1e-5;
  TORCH_ARG(double, dead_code_threshold) = 1.0;
  TORCH_ARG(double, commitment_weight) = 0.02;
  TORCH_ARG(double, quantizer_dropout_prob) = 0.2;
  TORCH_ARG(double, code_mask_fraction) = 0.0;  // the paper's code masking; 0 = off

 public:  // TORCH_ARG leaves the struct in private access
  MotionConvOptions conv_options() const;
  ResidualVQOptions rvq_options() const;
  int64_t frames_per_token() const { return conv_options().frames_per_latent(); }
  // UsageError naming the first option out of range.
  void validate() const;
};

struct TokenizerOutput {
  torch::Tensor reconstruction;   // (B, T, input_dim)
  torch::Tensor latents;          // (B, T / 4, code_dim): encoder output, before quantisation
  ResidualVQOutput quantization;  // tokens, losses and codebook usage
};

class TokenizerImpl : public torch::nn::Cloneable<TokenizerImpl> {
 public:
  explicit TokenizerImpl(TokenizerOptions options);
  void reset() override;

  // Encode, quantise, decode one batch of windows; T must be a multiple of 4.
  TokenizerOutput forward(const torch::Tensor& features);
  // Double-round training (paper §3.1): round 1 encodes and decodes frames [0, split);
  // round 2 encodes [split, T) with a FRESH encoder state, as if a new segment started,
  // while the decoder CONTINUES from its state after round 1. The reconstruction covers
  // the whole window. `split` must be a multiple of 4 inside (0, T).
  TokenizerOutput forward_double_round(const torch::Tensor& window, int64_t split);
  // A split for forward_double_round drawn uniformly over the token boundaries inside a
  // window of `frames` frames (at least 2 tokens), from the CPU generator.
  int64_t sample_split(int64_t frames) const;

  // (B, T, D) -> (B, Q, floor(T / 4)); trailing frames that complete no token are dropped.
  torch::Tensor tokenize(const torch::Tensor& features);
  // (B, q, T') with q <= Q (the first q layers) -> (B, 4·T', D).
  torch::Tensor detokenize(const torch::Tensor& indices);
  // Streaming: any chunk of frames -> the tokens it completes.
  torch::Tensor tokenize_stream(const torch::Tensor& chunk, EncoderState& state);
  // Streaming: a chunk of tokens -> their frames, continuing the decoder's state.
  torch::Tensor detokenize_stream(const torch::Tensor& indices, DecoderState& state);

  TokenizerOptions options;
  MotionEncoder encoder{nullptr};
  ResidualVQ quantizer{nullptr};
  MotionDecoder decoder{nullptr};

 private:
  TokenizerOutput quantize_and_decode(const torch::Tensor& latents);
};
TORCH_MODULE(Tokenizer);

}  // namespace ms::model
