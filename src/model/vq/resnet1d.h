// Dilated residual stack (T2M-GPT / MoMask "Resnet1D"), made causal and streamable.
// Each block is pre-activation: x + dropout(conv1x1(relu(dilated_causal_conv3(relu(x))))).
#pragma once
#include <torch/torch.h>

#include <cstdint>
#include <vector>

#include "src/model/vq/causal_conv.h"
#include "src/model/nn/dropout.h"

namespace ms::model {

struct ResidualConvBlockOptions {
  ResidualConvBlockOptions(int64_t channels, int64_t dilation) : channels_(channels), dilation_(dilation) {}
  TORCH_ARG(int64_t, channels);
  TORCH_ARG(int64_t, dilation);
  TORCH_ARG(int64_t, kernel_size) = 3;
  TORCH_ARG(double, dropout) = 0.0;  // on the block's output, before the skip sum
};

class ResidualConvBlockImpl : public torch::nn::Cloneable<ResidualConvBlockImpl> {
 public:
  explicit ResidualConvBlockImpl(ResidualConvBlockOptions options);
  void reset() override;

  torch::Tensor forward(const torch::Tensor& input);  // (B, T, C) -> (B, T, C)
  // Only the dilated conv looks back in time; the 1x1 conv needs no state.
  torch::Tensor stream(const torch::Tensor& chunk, CausalConv1dState& state);

  ResidualConvBlockOptions options;
  CausalConv1d dilated_conv{nullptr};
  CausalConv1d pointwise_conv{nullptr};
  Dropout dropout{nullptr};
};
TORCH_MODULE(ResidualConvBlock);

struct ResNet1DOptions {
  ResNet1DOptions(int64_t channels, int64_t depth) : channels_(channels), depth_(depth) {}
  TORCH_ARG(int64_t, channels);
  TORCH_ARG(int64_t, depth);
  // Block i has dilation growth^i ...
  TORCH_ARG(int64_t, dilation_growth) = 3;
  // ... in reverse order (9, 3, 1 for depth 3), as the reference implementations do.
  TORCH_ARG(bool, reverse_dilation) = true;
  TORCH_ARG(double, dropout) = 0.0;  // each block's
};

struct ResNet1DState {
  std::vector<CausalConv1dState> blocks;  // one per block; empty = start of a stream
};

class ResNet1DImpl : public torch::nn::Cloneable<ResNet1DImpl> {
 public:
  explicit ResNet1DImpl(ResNet1DOptions options);
  void reset() override;

  torch::Tensor forward(const torch::Tensor& input);  // (B, T, C) -> (B, T, C)
  torch::Tensor stream(const torch::Tensor& chunk, ResNet1DState& state);

  ResNet1DOptions options;
  std::vector<ResidualConvBlock> blocks;
};
TORCH_MODULE(ResNet1D);

}  // namespace ms::model
