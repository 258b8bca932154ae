#include "src/model/causal_conv.h"

namespace ms::model {

CausalConv1dImpl::CausalConv1dImpl(CausalConv1dOptions options_) : options(std::move(options_)) { reset(); }

void CausalConv1dImpl::reset() {
  TORCH_CHECK(options.in_channels() > 0 && options.out_channels() > 0, "CausalConv1d: channels must be positive");
  TORCH_CHECK(options.kernel_size() > 0 && options.stride() > 0 && options.dilation() > 0,
              "CausalConv1d: kernel_size, stride and dilation must be positive");
  TORCH_CHECK(receptive_field() >= options.stride(), "CausalConv1d: a stride larger than the receptive field (",
              receptive_field(), ") would skip input frames");
  conv = register_module("conv", torch::nn::Conv1d(torch::nn::Conv1dOptions(options.in_channels(),
                                                                            options.out_channels(),
                                                                            options.kernel_size())
                                                       .stride(options.stride())
                                                       .dilation(options.dilation())));
}

torch::Tensor CausalConv1dImpl::forward(const torch::Tensor& input) {
  // A whole sequence is a stream of one chunk: one code path, so the two cannot drift apart.
  CausalConv1dState fresh;
  return stream(input, fresh);
}

torch::Tensor CausalConv1dImpl::stream(const torch::Tensor& chunk, CausalConv1dState& state) {
  TORCH_CHECK(chunk.dim() == 3 && chunk.size(1) == options.in_channels(), "CausalConv1d: expected (B, ",
              options.in_channels(), ", T), got ", chunk.sizes());
  const torch::Tensor history =
      state.pending.defined() ? state.pending
                              : torch::zeros({chunk.size(0), options.in_channels(), left_padding()}, chunk.options());
  const torch::Tensor buffered = torch::cat({history, chunk}, 2);
  const int64_t length = buffered.size(2);
  const int64_t window = receptive_field();
  const int64_t stride = options.stride();
  const int64_t outputs = length >= window ? (length - window) / stride + 1 : 0;
  const int64_t consumed = outputs * stride;
  state.pending = buffered.narrow(2, consumed, length - consumed).contiguous();
  if (outputs == 0) return torch::zeros({chunk.size(0), options.out_channels(), 0}, chunk.options());
  return conv->forward(buffered.narrow(2, 0, (outputs - 1) * stride + window));
}

}  // namespace ms::model
