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

torch::Tensor LinearImpl::forward_through(const torch::Tensor& input, Epilogue epilogue) {
  if (packed_ && uses_packed_weights(input, weight)) return (*packed_)(input, epilogue);
  const torch::Tensor y = linear_on_rows(input, weight, bias);
  switch (epilogue) {
    case Epilogue::kGelu: return torch::gelu(y);
    case Epilogue::kQuickGelu: return y * torch::sigmoid(1.702 * y);
    case Epilogue::kNone: break;
  }
  return y;
}

torch::Tensor LinearImpl::forward_plus(const torch::Tensor& input, const torch::Tensor& residual) {
  if (packed_ && uses_packed_weights(input, weight) && !(torch::GradMode::is_enabled() && residual.requires_grad()))
    return packed_->plus(input, residual);
  return residual + linear_on_rows(input, weight, bias);
}

void LinearImpl::pack_for_inference() {
  packed_ = PackedMatmul::for_inference(weight, bias);
}

}  // namespace ms::model
