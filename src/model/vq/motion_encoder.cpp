#include "src/model/vq/motion_encoder.h"

namespace ms::model {

DownsampleBlockImpl::DownsampleBlockImpl(MotionConvOptions options_) : options(std::move(options_)) { reset(); }

void DownsampleBlockImpl::reset() {
  // Kernel 2·stride (k4 s2), as in T2M-GPT: each output mixes two stride blocks.
  downsample = register_module(
      "downsample",
      CausalConv1d(CausalConv1dOptions(options.width(), options.width(), 2 * options.stride()).stride(options.stride())));
  resnet = register_module("resnet", ResNet1D(ResNet1DOptions(options.width(), options.depth())
                                                  .dilation_growth(options.dilation_growth())
                                                  .dropout(options.dropout())));
}

torch::Tensor DownsampleBlockImpl::forward(const torch::Tensor& input) {
  DownsampleBlockState fresh;
  return stream(input, fresh);
}

torch::Tensor DownsampleBlockImpl::stream(const torch::Tensor& chunk, DownsampleBlockState& state) {
  return resnet->stream(downsample->stream(chunk, state.downsample), state.resnet);
}

MotionEncoderImpl::MotionEncoderImpl(MotionConvOptions options_) : options(std::move(options_)) { reset(); }

void MotionEncoderImpl::reset() {
  TORCH_CHECK(options.down_t() >= 0 && options.stride() > 0, "MotionEncoder: down_t >= 0 and stride > 0 required");
  input_conv = register_module("input_conv", CausalConv1d(CausalConv1dOptions(options.input_dim(), options.width(), 3)));
  blocks.clear();
  for (int64_t i = 0; i < options.down_t(); ++i)
    blocks.push_back(register_module("down_" + std::to_string(i), DownsampleBlock(options)));
  output_conv = register_module("output_conv", CausalConv1d(CausalConv1dOptions(options.width(), options.width(), 3)));
  projection = register_module("projection", CausalConv1d(CausalConv1dOptions(options.width(), options.code_dim(), 1)));
}

torch::Tensor MotionEncoderImpl::forward(const torch::Tensor& features) {
  EncoderState fresh;
  return stream(features, fresh);
}

torch::Tensor MotionEncoderImpl::stream(const torch::Tensor& chunk, EncoderState& state) {
  TORCH_CHECK(chunk.dim() == 3 && chunk.size(2) == options.input_dim(), "MotionEncoder: expected (B, T, ",
              options.input_dim(), ") features, got ", chunk.sizes());
  torch::Tensor hidden = torch::relu(input_conv->stream(chunk, state.input));
  state.blocks.resize(blocks.size());
  for (size_t i = 0; i < blocks.size(); ++i) hidden = blocks[i]->stream(hidden, state.blocks[i]);
  return projection->forward(output_conv->stream(hidden, state.output));
}

}  // namespace ms::model
