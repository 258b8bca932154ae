#include "src/model/inference_weights.h"

#include <torch/torch.h>

#include "src/model/attention.h"
#include "src/model/causal_conv.h"
#include "src/model/linear.h"
#include "src/model/residual_transformer.h"

namespace ms::model {

void store_matmul_weights_for_inference(torch::nn::Module& module, Precision precision) {
  if (precision != Precision::kBFloat16) return;
  torch::NoGradGuard no_grad;
  const auto store = [](torch::Tensor& parameter) {
    if (parameter.defined() && parameter.scalar_type() == torch::kFloat32)
      parameter.set_data(parameter.to(torch::kBFloat16));
  };
  for (const auto& child : module.modules(/*include_self=*/true)) {
    if (auto* linear = dynamic_cast<torch::nn::LinearImpl*>(child.get())) {
      store(linear->weight);
      if (auto* packable = dynamic_cast<LinearImpl*>(linear)) packable->pack_for_inference();
    } else if (auto* conv = dynamic_cast<torch::nn::Conv1dImpl*>(child.get())) {
      store(conv->weight);
    } else if (auto* attention = dynamic_cast<MultiheadAttentionImpl*>(child.get())) {
      store(attention->in_proj_weight);
      attention->pack_for_inference();
    } else if (auto* residual = dynamic_cast<ResidualTransformerImpl*>(child.get())) {
      residual->pack_for_inference();
    } else if (auto* causal = dynamic_cast<CausalConv1dImpl*>(child.get())) {
      causal->pack_for_inference();
    }
  }
}

}  // namespace ms::model
