// Causal motion decoder: latents (B, T', code_dim) -> features (B, F·T', input_dim), with
// F = stride^down_t frames per latent (4 by default, see tokenizer.h).
// 1x1 projection code_dim -> width, conv(k3)+ReLU, down_t x [ResNet1D -> nearest x stride
// upsampling -> causal conv(k3)], conv(k3)+ReLU, conv(k3) -> input_dim.
// Every conv is stride 1 and causal, so frames F·t..F·t+F−1 come out as soon as latent t
// arrives, and decoded frame f depends on latents <= floor(f / F) only.
#pragma once
#include <torch/torch.h>

#include <vector>

#include "src/model/vq/causal_conv.h"
#include "src/model/vq/tokenizer_options.h"
#include "src/model/vq/resnet1d.h"

namespace ms::model {

struct UpsampleBlockState {
  ResNet1DState resnet;
  CausalConv1dState conv;
};

class UpsampleBlockImpl : public torch::nn::Cloneable<UpsampleBlockImpl> {
 public:
  explicit UpsampleBlockImpl(MotionConvOptions options);
  void reset() override;
  torch::Tensor forward(const torch::Tensor& input);  // (B, T, W) -> (B, T · stride, W)
  // Nearest upsampling maps each input frame to `stride` output frames on its own, so it
  // needs no state; the conv after it carries its left context.
  torch::Tensor stream(const torch::Tensor& chunk, UpsampleBlockState& state);

  MotionConvOptions options;
  ResNet1D resnet{nullptr};
  CausalConv1d conv{nullptr};
};
TORCH_MODULE(UpsampleBlock);

// Everything a decoder stream carries between chunks; default-constructed = fresh.
struct DecoderState {
  CausalConv1dState input;
  std::vector<UpsampleBlockState> blocks;
  CausalConv1dState output;
  CausalConv1dState final;

  // Tensor elements held: what streaming carries from one chunk to the next.
  int64_t elements() const;
};

class MotionDecoderImpl : public torch::nn::Cloneable<MotionDecoderImpl> {
 public:
  explicit MotionDecoderImpl(MotionConvOptions options);
  void reset() override;

  // (B, T', code_dim) -> (B, T' · frames_per_latent, input_dim)
  torch::Tensor forward(const torch::Tensor& latents);
  // A chunk of latents -> all its frames at once; state carries the convs' left context.
  torch::Tensor stream(const torch::Tensor& chunk, DecoderState& state);

  MotionConvOptions options;
  CausalConv1d projection{nullptr};  // 1x1: code_dim -> width
  CausalConv1d input_conv{nullptr};
  std::vector<UpsampleBlock> blocks;
  CausalConv1d output_conv{nullptr};
  CausalConv1d final_conv{nullptr};  // width -> input_dim
};
TORCH_MODULE(MotionDecoder);

}  // namespace ms::model
