#include "src/model/vq/causal_conv.h"

#include "src/model/nn/precision.h"

namespace ms::model {

CausalConv1dImpl::CausalConv1dImpl(CausalConv1dOptions options_) : options(std::move(options_)) { reset(); }

void CausalConv1dImpl::reset() {
  prepared.reset();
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
  TORCH_CHECK(chunk.dim() == 3 && chunk.size(2) == options.in_channels(), "CausalConv1d: expected (B, T, ",
              options.in_channels(), "), got ", chunk.sizes());
  torch::Tensor buffered = chunk;
  if (state.pending.defined())
    buffered = torch::cat({state.pending, chunk}, 1);
  else if (left_padding() > 0)
    buffered = torch::cat({torch::zeros({chunk.size(0), left_padding(), options.in_channels()}, chunk.options()), chunk}, 1);
  const int64_t length = buffered.size(1);
  const int64_t window = receptive_field();
  const int64_t stride = options.stride();
  const int64_t outputs = length >= window ? (length - window) / stride + 1 : 0;
  const int64_t consumed = outputs * stride;
  state.pending = buffered.narrow(1, consumed, length - consumed).contiguous();
  if (outputs == 0) return torch::zeros({chunk.size(0), 0, options.out_channels()}, chunk.options());
  return convolve(buffered, outputs);
}

torch::Tensor CausalConv1dImpl::convolve(const torch::Tensor& buffered, int64_t outputs) {
  if (!products_in_bfloat16(buffered))
    return conv->forward(buffered.narrow(1, 0, (outputs - 1) * options.stride() + receptive_field()).transpose(1, 2))
        .transpose(1, 2);
  const int64_t kernel = options.kernel_size(), stride = options.stride(), dilation = options.dilation();
  // Tap j of output t is input frame stride·t + j·dilation: the taps side by side, tap-major,
  // against the weight (C_out, C_in, k) reordered to (C_out, k·C_in).
  torch::Tensor taps;
  if (kernel == 1 && stride == 1) {
    taps = buffered.narrow(1, 0, outputs);
  } else {
    std::vector<torch::Tensor> tap;
    tap.reserve(static_cast<size_t>(kernel));
    for (int64_t j = 0; j < kernel; ++j)
      tap.push_back(buffered.slice(1, j * dilation, j * dilation + (outputs - 1) * stride + 1, stride));
    taps = torch::cat(tap, 2);
  }
  if (prepared)
    if (torch::Tensor y = prepared->multiply(taps, Epilogue::kNone); y.defined()) return y;
  return torch::linear(taps, tap_major_weight(), conv->bias);
}

torch::Tensor CausalConv1dImpl::tap_major_weight() const {
  return conv->weight.permute({0, 2, 1}).reshape({options.out_channels(), -1});
}

}  // namespace ms::model
