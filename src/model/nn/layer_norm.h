// torch::nn::LayerNorm that reads a bfloat16 or float16 input as float32: under bfloat16
// autocast (model/nn/precision.h) a layer norm is a float32 island, as CUDA autocast makes it
// and as LibTorch 1.13's CPU kernel needs (it rejects bfloat16 inputs with float32
// weights). The same parameters and names, so checkpoints and CLIP weights load unchanged.
#pragma once
#include <torch/torch.h>

namespace ms::model {

class LayerNormImpl : public torch::nn::LayerNormImpl {
 public:
  using torch::nn::LayerNormImpl::LayerNormImpl;
  torch::Tensor forward(const torch::Tensor& input);
  // forward(input) for matrix products to read: the backend's where it takes it (the
  // kernels normalise in float32 and write bfloat16 in one pass, the values the products
  // would have rounded forward(input) to), else forward(input).
  torch::Tensor forward_for_products(const torch::Tensor& input);
};
TORCH_MODULE(LayerNorm);

}  // namespace ms::model
