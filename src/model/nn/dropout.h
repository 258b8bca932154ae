// torch::nn::Dropout's module, asking the backend first (model/nn/backend.h): the kernel
// backend draws its mask faster on the CPU (kernels/fast_dropout.h).
#pragma once
#include <torch/torch.h>

namespace ms::model {

// `x` with each element zeroed with probability `p` and the rest scaled by 1/(1-p) when
// `training`, else `x` itself (torch.nn.functional.dropout's contract).
torch::Tensor dropout(const torch::Tensor& x, double p, bool training);

struct DropoutOptions {
  DropoutOptions(double p = 0.5) : p_(p) {}  // NOLINT: implicit, as torch::nn::DropoutOptions
  TORCH_ARG(double, p);
};

// torch::nn::Dropout's module (no parameters: checkpoints are unchanged).
class DropoutImpl : public torch::nn::Cloneable<DropoutImpl> {
 public:
  explicit DropoutImpl(DropoutOptions options = {}) : options(options) {}
  void reset() override {}
  torch::Tensor forward(const torch::Tensor& x) { return model::dropout(x, options.p(), is_training()); }
  DropoutOptions options;
};
TORCH_MODULE(Dropout);

}  // namespace ms::model
