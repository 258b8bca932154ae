// torch::nn::Linear whose forward pass runs on the weight as a backend prepared it for
// inference where the backend takes the input (model/nn/backend.h; inference_weights.h
// prepares it). The same parameters and names, so checkpoints and CLIP weights load
// unchanged.
#pragma once
#include <torch/torch.h>

#include <memory>

#include "src/model/nn/backend.h"

namespace ms::model {

// F::linear on `x` seen as rows (..., K) -> (..., N): LibTorch 1.13 runs a 3-D input as
// matmul and a separate bias add, a 2-D one as one addmm.
torch::Tensor linear_on_rows(const torch::Tensor& x, const torch::Tensor& weight, const torch::Tensor& bias);
// epilogue(y) in LibTorch operators.
torch::Tensor apply_epilogue(const torch::Tensor& y, Epilogue epilogue);

class LinearImpl : public torch::nn::LinearImpl {
 public:
  using torch::nn::LinearImpl::LinearImpl;
  torch::Tensor forward(const torch::Tensor& input);
  // epilogue(forward(input)): inside the product where the backend takes it.
  torch::Tensor forward_through(const torch::Tensor& input, Epilogue epilogue);
  // residual + forward(input), in float32 where the product ran in bfloat16: inside the
  // product where the backend takes it.
  torch::Tensor forward_plus(const torch::Tensor& input, const torch::Tensor& residual);

  // The weight as the backend prepared it, or null (inference_weights.h).
  std::shared_ptr<const PreparedProduct> prepared;
};
TORCH_MODULE(Linear);

}  // namespace ms::model
