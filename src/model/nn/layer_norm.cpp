#include "src/model/nn/layer_norm.h"

#include "src/model/nn/backend.h"
#include "src/model/nn/precision.h"

namespace ms::model {

torch::Tensor LayerNormImpl::forward(const torch::Tensor& input) {
  return torch::nn::LayerNormImpl::forward(at_least_float32(input));
}

torch::Tensor LayerNormImpl::forward_for_products(const torch::Tensor& input) {
  if (torch::Tensor y = backend().normalise_for_products(*this, input); y.defined()) return y;
  return forward(input);
}

}  // namespace ms::model
