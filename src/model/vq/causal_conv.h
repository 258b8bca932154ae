// Causal 1D convolution along time, runnable on a whole sequence or chunk by chunk.
//
// Layout (B, T, C), time-major like the features and latents around it. The weights are a
// torch::nn::Conv1d's (its initialisation and checkpoint entries). In bfloat16 the product
// is one matrix product over the kernel's taps laid side by side (B·T rows × k·C_in): on
// CPU that avoids oneDNN's reorders between LibTorch's (B, C, T) and its blocked layout
// around every convolution and its slow gemm path for the dilated backward passes
// (docs/performance.md, "Precision"); on CUDA it is one GEMM. In float32 LibTorch's
// convolution is faster on CPU than OpenBLAS's sgemm and is used instead.
//
// Output frame t is computed from the input
// window that ENDS at input frame stride·t + stride − 1: nothing later is ever read, and
// a strided conv emits an output as soon as the last frame of its stride block arrives.
// The left padding is therefore (k−1)·dilation + 1 − stride, which is (k−1)·dilation for
// stride 1. (Padding (k−1)·dilation on a strided conv would end the window at stride·t and
// leave the last stride−1 frames of every block to the next output: a token of several
// frames would then only see the first of them.)
#pragma once
#include <memory>

#include "src/model/nn/backend.h"
#include <torch/torch.h>

#include <cstdint>

namespace ms::model {

struct CausalConv1dOptions {
  CausalConv1dOptions(int64_t in_channels, int64_t out_channels, int64_t kernel_size)
      : in_channels_(in_channels), out_channels_(out_channels), kernel_size_(kernel_size) {}
  TORCH_ARG(int64_t, in_channels);
  TORCH_ARG(int64_t, out_channels);
  TORCH_ARG(int64_t, kernel_size);
  TORCH_ARG(int64_t, stride) = 1;
  TORCH_ARG(int64_t, dilation) = 1;
};

// What a stream carries from one chunk to the next: the input frames the next outputs
// still need (left context, plus the frames of a stride block not yet complete).
// Default-constructed = start of a stream, where the context is zeros exactly as the
// padding of a whole-sequence pass.
struct CausalConv1dState {
  torch::Tensor pending;  // (B, n, C_in), n in [left_padding, left_padding + stride)
};

class CausalConv1dImpl : public torch::nn::Cloneable<CausalConv1dImpl> {
 public:
  explicit CausalConv1dImpl(CausalConv1dOptions options);
  void reset() override;

  // Whole sequence (B, T, C_in) -> (B, floor(T / stride), C_out).
  torch::Tensor forward(const torch::Tensor& input);
  // One chunk of a stream (any length, 0 included) -> every output that the frames seen
  // so far complete. Concatenated chunk outputs equal forward() on the concatenated input.
  torch::Tensor stream(const torch::Tensor& chunk, CausalConv1dState& state);

  int64_t receptive_field() const { return (options.kernel_size() - 1) * options.dilation() + 1; }
  int64_t left_padding() const { return receptive_field() - options.stride(); }

  torch::Tensor tap_major_weight() const;  // (C_out, k·C_in)

  CausalConv1dOptions options;
  torch::nn::Conv1d conv{nullptr};
  // tap_major_weight() as the backend prepared it (inference_weights.h), or null:
  // otherwise the reorder is a copy of the whole weight on every bfloat16 call, once per
  // convolution and streamed chunk.
  std::shared_ptr<const PreparedProduct> prepared;

 private:
  // The `outputs` frames of a buffered window (B, L, C_in) that starts with the left context.
  torch::Tensor convolve(const torch::Tensor& buffered, int64_t outputs);
};
TORCH_MODULE(CausalConv1d);

}  // namespace ms::model
