// The length estimator (MoMask, T2M): pooled text feature -> a distribution over the
// number of motion tokens (0..max_tokens), an MLP as in MoMask/T2M.
#pragma once
#include <torch/torch.h>

#include "src/model/transformer/transformer_options.h"

namespace ms::model {

class LengthEstimatorImpl : public torch::nn::Cloneable<LengthEstimatorImpl> {
 public:
  explicit LengthEstimatorImpl(LengthEstimatorOptions options);
  void reset() override;
  torch::Tensor forward(const torch::Tensor& pooled);  // (B, text_dim) -> (B, max_tokens + 1) logits

  LengthEstimatorOptions options;
  torch::nn::Sequential layers{nullptr};
};
TORCH_MODULE(LengthEstimator);

}  // namespace ms::model
