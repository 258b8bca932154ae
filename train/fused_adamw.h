// torch::optim::AdamW with its update in one pass over each parameter. LibTorch 1.13's
// step runs about ten tensor operations a parameter (decay, two moments, the
// denominator's square root, division and sum, the update), each a pass over memory;
// here each element's parameter, gradient and moments are read once and written once.
// The options, state (AdamWParamState) and archives are AdamW's own, so checkpoints move
// freely between the two. For float32 CPU parameters without AMSGrad; for anything else
// (CUDA included, whose kernels are not the bottleneck) the whole step is AdamW's.
#pragma once
#include <torch/torch.h>

namespace ms::train {

class FusedAdamW : public torch::optim::AdamW {
 public:
  using torch::optim::AdamW::AdamW;
  torch::Tensor step(LossClosure closure = nullptr) override;
};

}  // namespace ms::train
