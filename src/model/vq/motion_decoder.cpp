#include "src/model/vq/motion_decoder.h"

namespace ms::model {

UpsampleBlockImpl::UpsampleBlockImpl(MotionConvOptions options_) : options(std::move(options_)) { reset(); }

void UpsampleBlockImpl::reset() {
  resnet = register_module("resnet", ResNet1D(ResNet1DOptions(options.width(), options.depth())
                                                  .dilation_growth(options.dilation_growth())
                                                  .dropout(options.dropout())));
  conv = register_module("conv", CausalConv1d(CausalConv1dOptions(options.width(), options.width(), 3)));
}

torch::Tensor UpsampleBlockImpl::forward(const torch::Tensor& input) {
  UpsampleBlockState fresh;
  return stream(input, fresh);
}

torch::Tensor UpsampleBlockImpl::stream(const torch::Tensor& chunk, UpsampleBlockState& state) {
  // Nearest-neighbour upsampling in time (B, T, C) -> (B, T · stride, C) as a broadcast
  // and one copy: repeat_interleave with a count builds an index tensor first, which
  // showed in LibTorch's profile of bench stream at 2-frame chunks.
  const torch::Tensor x = resnet->stream(chunk, state.resnet);
  const torch::Tensor upsampled =
      x.unsqueeze(2).expand({x.size(0), x.size(1), options.stride(), x.size(2)}).reshape({x.size(0), -1, x.size(2)});
  return conv->stream(upsampled, state.conv);
}

int64_t DecoderState::elements() const {
  const auto held = [](const CausalConv1dState& s) { return s.pending.defined() ? s.pending.numel() : int64_t{0}; };
  int64_t n = held(input) + held(output) + held(final);
  for (const auto& block : blocks) {
    n += held(block.conv);
    for (const auto& conv : block.resnet.blocks) n += held(conv);
  }
  return n;
}

MotionDecoderImpl::MotionDecoderImpl(MotionConvOptions options_) : options(std::move(options_)) { reset(); }

void MotionDecoderImpl::reset() {
  TORCH_CHECK(options.down_t() >= 0 && options.stride() > 0, "MotionDecoder: down_t >= 0 and stride > 0 required");
  projection = register_module("projection", CausalConv1d(CausalConv1dOptions(options.code_dim(), options.width(), 1)));
  input_conv = register_module("input_conv", CausalConv1d(CausalConv1dOptions(options.width(), options.width(), 3)));
  blocks.clear();
  for (int64_t i = 0; i < options.down_t(); ++i)
    blocks.push_back(register_module("up_" + std::to_string(i), UpsampleBlock(options)));
  output_conv = register_module("output_conv", CausalConv1d(CausalConv1dOptions(options.width(), options.width(), 3)));
  final_conv = register_module("final_conv", CausalConv1d(CausalConv1dOptions(options.width(), options.input_dim(), 3)));
}

torch::Tensor MotionDecoderImpl::forward(const torch::Tensor& latents) {
  DecoderState fresh;
  return stream(latents, fresh);
}

torch::Tensor MotionDecoderImpl::stream(const torch::Tensor& chunk, DecoderState& state) {
  TORCH_CHECK(chunk.dim() == 3 && chunk.size(2) == options.code_dim(), "MotionDecoder: expected (B, T', ",
              options.code_dim(), ") latents, got ", chunk.sizes());
  torch::Tensor hidden = torch::relu(input_conv->stream(projection->forward(chunk), state.input));
  state.blocks.resize(blocks.size());
  for (size_t i = 0; i < blocks.size(); ++i) hidden = blocks[i]->stream(hidden, state.blocks[i]);
  hidden = torch::relu(output_conv->stream(hidden, state.output));
  return final_conv->stream(hidden, state.final);
}

}  // namespace ms::model
