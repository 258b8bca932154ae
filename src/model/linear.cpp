#include "src/model/linear.h"

#include <spdlog/spdlog.h>

#include <mutex>

#include "src/model/precision.h"

namespace ms::model {

bool uses_packed_weights(const torch::Tensor& x, const torch::Tensor& weight) {
  const bool records_gradient = torch::GradMode::is_enabled() && (x.requires_grad() || weight.requires_grad());
  return x.is_cpu() && products_in_bfloat16(x) && !records_gradient;
}

const PackedMatmul* packed_for(const std::shared_ptr<const PackedMatmul>& packed, const torch::Tensor& x,
                               const torch::Tensor& weight) {
  if (!packed || !uses_packed_weights(x, weight)) return nullptr;
  if (packed->is_current()) return packed.get();
  static std::once_flag warned;
  std::call_once(warned, [] {
    spdlog::warn("a weight changed after it was packed for inference: its products run on the parameters (slower) "
                 "until store_matmul_weights_for_inference packs them again");
  });
  return nullptr;
}

torch::Tensor linear_on_rows(const torch::Tensor& x, const torch::Tensor& weight, const torch::Tensor& bias) {
  if (x.dim() <= 2) return torch::nn::functional::linear(x, weight, bias);
  std::vector<int64_t> sizes = x.sizes().vec();
  sizes.back() = weight.size(0);
  return torch::nn::functional::linear(x.reshape({-1, x.size(-1)}), weight, bias).view(sizes);
}

torch::Tensor LinearImpl::forward(const torch::Tensor& input) {
  if (const PackedMatmul* packed = packed_for(packed_, input, weight)) return (*packed)(input);
  return linear_on_rows(input, weight, bias);
}

torch::Tensor LinearImpl::forward_through(const torch::Tensor& input, Epilogue epilogue) {
  if (const PackedMatmul* packed = packed_for(packed_, input, weight)) return (*packed)(input, epilogue);
  const torch::Tensor y = linear_on_rows(input, weight, bias);
  switch (epilogue) {
    case Epilogue::kGelu: return torch::gelu(y);
    case Epilogue::kQuickGelu: return y * torch::sigmoid(1.702 * y);
    case Epilogue::kNone: break;
  }
  return y;
}

torch::Tensor LinearImpl::forward_plus(const torch::Tensor& input, const torch::Tensor& residual) {
  if (!(torch::GradMode::is_enabled() && residual.requires_grad()))
    if (const PackedMatmul* packed = packed_for(packed_, input, weight)) return packed->plus(input, residual);
  return residual + linear_on_rows(input, weight, bias);
}

const FewRowMatmul* LinearImpl::few_row_kernels(const torch::Tensor& probe, int64_t rows) const {
  const PackedMatmul* packed = packed_for(packed_, probe, weight);
  return packed ? packed->few_row_kernels(rows) : nullptr;
}

void LinearImpl::pack_for_inference() {
  packed_ = PackedMatmul::for_inference(weight, bias);
}

}  // namespace ms::model
