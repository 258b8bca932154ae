#include "src/model/linear.h"

#include "src/model/precision.h"

namespace ms::model {

bool uses_packed_weights(const torch::Tensor& x, const torch::Tensor& weight) {
  const bool records_gradient = torch::GradMode::is_enabled() && (x.requires_grad() || weight.requires_grad());
  return x.is_cpu() && products_in_bfloat16(x) && !records_gradient;
}

torch::Tensor linear_on_rows(const torch::Tensor& x, const torch::Tensor& weight, const torch::Tensor& bias) {
  if (x.dim() <= 2) return torch::nn::functional::linear(x, weight, bias);
  std::vector<int64_t> sizes = x.sizes().vec();
  sizes.back() = weight.size(0);
  return torch::nn::functional::linear(x.reshape({-1, x.size(-1)}), weight, bias).view(sizes);
}

torch::Tensor LinearImpl::forward(const torch::Tensor& input) {
  if (packed_ && uses_packed_weights(input, weight)) return (*packed_)(input);
  return linear_on_rows(input, weight, bias);
}

void LinearImpl::pack_for_inference() {
  if (PackedMatmul::available() && weight.is_cpu()) packed_ = std::make_shared<const PackedMatmul>(weight, bias);
}

}  // namespace ms::model
