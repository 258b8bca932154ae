#include "src/model/nn/linear.h"

namespace ms::model {

torch::Tensor linear_on_rows(const torch::Tensor& x, const torch::Tensor& weight, const torch::Tensor& bias) {
  if (x.dim() <= 2) return torch::nn::functional::linear(x, weight, bias);
  std::vector<int64_t> sizes = x.sizes().vec();
  sizes.back() = weight.size(0);
  return torch::nn::functional::linear(x.reshape({-1, x.size(-1)}), weight, bias).view(sizes);
}

torch::Tensor apply_epilogue(const torch::Tensor& y, Epilogue epilogue) {
  switch (epilogue) {
    case Epilogue::kGelu: return torch::gelu(y);
    case Epilogue::kQuickGelu: return y * torch::sigmoid(1.702 * y);
    case Epilogue::kNone: break;
  }
  return y;
}

torch::Tensor LinearImpl::forward(const torch::Tensor& input) { return forward_through(input, Epilogue::kNone); }

torch::Tensor LinearImpl::forward_through(const torch::Tensor& input, Epilogue epilogue) {
  if (prepared)
    if (torch::Tensor y = prepared->multiply(input, epilogue); y.defined()) return y;
  return apply_epilogue(linear_on_rows(input, weight, bias), epilogue);
}

torch::Tensor LinearImpl::forward_plus(const torch::Tensor& input, const torch::Tensor& residual) {
  if (prepared && !(torch::GradMode::is_enabled() && residual.requires_grad()))
    if (torch::Tensor y = prepared->multiply_plus(input, residual); y.defined()) return y;
  return residual + linear_on_rows(input, weight, bias);
}

}  // namespace ms::model
