// Causal motion encoder: features (B, T, input_dim) -> latents (B, T / F, code_dim), F =
// stride^down_t frames per latent (4 by default, see tokenizer.h).
// Conv(k3)+ReLU, down_t x [strided causal conv (k = 2·stride) -> ResNet1D], conv(k3),
// then a 1x1 projection down to the code dimension. Latent t sees frames <= 4t+3 only.
#pragma once
#include <torch/torch.h>

#include <vector>

#include "src/model/vq/causal_conv.h"
#include "src/model/vq/tokenizer_options.h"
#include "src/model/vq/resnet1d.h"

namespace ms::model {

struct DownsampleBlockState {
  CausalConv1dState downsample;
  ResNet1DState resnet;
};

class DownsampleBlockImpl : public torch::nn::Cloneable<DownsampleBlockImpl> {
 public:
  explicit DownsampleBlockImpl(MotionConvOptions options);
  void reset() override;
  torch::Tensor forward(const torch::Tensor& input);  // (B, T, W) -> (B, T / stride, W)
  torch::Tensor stream(const torch::Tensor& chunk, DownsampleBlockState& state);

  MotionConvOptions options;
  CausalConv1d downsample{nullptr};
  ResNet1D resnet{nullptr};
};
TORCH_MODULE(DownsampleBlock);

// Everything an encoder stream carries between chunks; default-constructed = fresh.
struct EncoderState {
  CausalConv1dState input;
  std::vector<DownsampleBlockState> blocks;
  CausalConv1dState output;
};

class MotionEncoderImpl : public torch::nn::Cloneable<MotionEncoderImpl> {
 public:
  explicit MotionEncoderImpl(MotionConvOptions options);
  void reset() override;

  // (B, T, input_dim) -> (B, floor(T / frames_per_latent), code_dim)
  torch::Tensor forward(const torch::Tensor& features);
  // Any chunk of frames -> the latents it completes (a chunk not aligned to F frames keeps
  // its remainder in `state` until the next one).
  torch::Tensor stream(const torch::Tensor& chunk, EncoderState& state);

  MotionConvOptions options;
  CausalConv1d input_conv{nullptr};
  std::vector<DownsampleBlock> blocks;
  CausalConv1d output_conv{nullptr};
  CausalConv1d projection{nullptr};  // 1x1: width -> code_dim
};
TORCH_MODULE(MotionEncoder);

}  // namespace ms::model
