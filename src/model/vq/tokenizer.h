// The causal RVQ-VAE motion tokenizer (paper §3.1): encoder -> residual VQ ->
// decoder, every conv causal, F = stride^down_t frames per token (4 by default: MoMask's
// and T2M-GPT's down_t 2 and stride 2; the paper gives no rate).
// Features are time-major (B, T, D) and already normalised; token indices are
// (B, num_quantizers, T / F), int64.
#pragma once
#include <torch/torch.h>

#include <cstdint>

#include "src/model/vq/motion_decoder.h"
#include "src/model/vq/motion_encoder.h"
#include "src/model/vq/tokenizer_options.h"
#include "src/model/vq/rvq.h"

namespace ms::model {

struct TokenizerOutput {
  torch::Tensor reconstruction;   // (B, T, input_dim)
  torch::Tensor latents;          // (B, T / F, code_dim): encoder output, before quantisation
  ResidualVQOutput quantization;  // tokens, losses and codebook usage
};

class TokenizerImpl : public torch::nn::Cloneable<TokenizerImpl> {
 public:
  explicit TokenizerImpl(TokenizerOptions options);
  void reset() override;

  // Encode, quantise, decode one batch of windows; T must be a multiple of F.
  TokenizerOutput forward(const torch::Tensor& features);
  // Double-round training (paper §3.1): round 1 encodes and decodes frames [0, split);
  // round 2 encodes [split, T) with a FRESH encoder state, as if a new segment started,
  // while the decoder CONTINUES from its state after round 1. The reconstruction covers
  // the whole window. `split` must be a multiple of F inside (0, T).
  TokenizerOutput forward_double_round(const torch::Tensor& window, int64_t split);
  // A split for forward_double_round drawn uniformly over the token boundaries inside a
  // window of `frames` frames (at least 2 tokens), from the CPU generator.
  int64_t sample_split(int64_t frames) const;

  // (B, T, D) -> (B, Q, floor(T / F)), F = options.frames_per_token(); trailing frames that complete no token are dropped.
  torch::Tensor tokenize(const torch::Tensor& features);
  // (B, q, T') with q <= Q (the first q layers) -> (B, F·T', D).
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
