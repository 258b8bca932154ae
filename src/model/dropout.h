// Dropout with a fast mask. LibTorch 1.13's CPU dropout draws its Bernoulli mask one
// element at a time from the locked Mersenne Twister (CPUGeneratorImpl::random64), a
// large share of a paper-size training step at the paper's dropout of 0.2. Here one 64-bit
// draw from LibTorch's generator seeds a SplitMix64 stream that gives four 16-bit uniforms
// per call, eight calls at a time with AVX-512, so runs stay reproducible from the seed
// (the trainer's per-step seeding covers it) and the mask costs little. SplitMix64 is
// counter-based: the threads draw their parts of the one stream, and the mask does not
// depend on their number or on the path. Keep probability is quantised to 1/65536. On
// CUDA, whose own dropout kernel is parallel already, LibTorch's is used.
#pragma once
#include <torch/torch.h>

namespace ms::model {

// `x` with each element zeroed with probability `p` and the rest scaled by 1/(1-p) when
// `training`, else `x` itself (torch.nn.functional.dropout's contract).
torch::Tensor fast_dropout(const torch::Tensor& x, double p, bool training);

struct DropoutOptions {
  DropoutOptions(double p = 0.5) : p_(p) {}  // NOLINT: implicit, as torch::nn::DropoutOptions
  TORCH_ARG(double, p);
};

// torch::nn::Dropout's module with this mask (no parameters: checkpoints are unchanged).
class DropoutImpl : public torch::nn::Cloneable<DropoutImpl> {
 public:
  explicit DropoutImpl(DropoutOptions options = {}) : options(options) {}
  void reset() override {}
  torch::Tensor forward(const torch::Tensor& x) { return fast_dropout(x, options.p(), is_training()); }
  DropoutOptions options;
};
TORCH_MODULE(Dropout);

}  // namespace ms::model
