#include "src/model/vq/resnet1d.h"

namespace ms::model {

ResidualConvBlockImpl::ResidualConvBlockImpl(ResidualConvBlockOptions options_) : options(std::move(options_)) {
  reset();
}

void ResidualConvBlockImpl::reset() {
  dilated_conv = register_module(
      "dilated_conv",
      CausalConv1d(CausalConv1dOptions(options.channels(), options.channels(), options.kernel_size())
                       .dilation(options.dilation())));
  pointwise_conv =
      register_module("pointwise_conv", CausalConv1d(CausalConv1dOptions(options.channels(), options.channels(), 1)));
  dropout = register_module("dropout", Dropout(options.dropout()));
}

torch::Tensor ResidualConvBlockImpl::forward(const torch::Tensor& input) {
  CausalConv1dState fresh;
  return stream(input, fresh);
}

torch::Tensor ResidualConvBlockImpl::stream(const torch::Tensor& chunk, CausalConv1dState& state) {
  torch::Tensor hidden = dilated_conv->stream(torch::relu(chunk), state);
  hidden = pointwise_conv->forward(torch::relu(hidden));
  return chunk + dropout->forward(hidden);
}

ResNet1DImpl::ResNet1DImpl(ResNet1DOptions options_) : options(std::move(options_)) { reset(); }

void ResNet1DImpl::reset() {
  TORCH_CHECK(options.depth() > 0 && options.dilation_growth() > 0, "ResNet1D: depth and dilation_growth must be positive");
  std::vector<int64_t> dilations;
  int64_t dilation = 1;
  for (int64_t i = 0; i < options.depth(); ++i, dilation *= options.dilation_growth()) dilations.push_back(dilation);
  if (options.reverse_dilation()) std::reverse(dilations.begin(), dilations.end());
  blocks.clear();
  for (size_t i = 0; i < dilations.size(); ++i)
    blocks.push_back(register_module("block_" + std::to_string(i),
                                     ResidualConvBlock(ResidualConvBlockOptions(options.channels(), dilations[i]).dropout(options.dropout()))));
}

torch::Tensor ResNet1DImpl::forward(const torch::Tensor& input) {
  ResNet1DState fresh;
  return stream(input, fresh);
}

torch::Tensor ResNet1DImpl::stream(const torch::Tensor& chunk, ResNet1DState& state) {
  state.blocks.resize(blocks.size());
  torch::Tensor hidden = chunk;
  for (size_t i = 0; i < blocks.size(); ++i) hidden = blocks[i]->stream(hidden, state.blocks[i]);
  return hidden;
}

}  // namespace ms::model
