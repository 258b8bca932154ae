#include "src/model/inference_weights.h"

#include <torch/torch.h>

#include "src/model/nn/attention.h"
#include "src/model/nn/backend.h"
#include "src/model/nn/linear.h"
#include "src/model/transformer/residual_transformer.h"
#include "src/model/vq/causal_conv.h"

namespace ms::model {

void store_matmul_weights_for_inference(torch::nn::Module& module, Precision precision) {
  if (precision != Precision::kBFloat16) return;
  torch::NoGradGuard no_grad;
  const Backend& chosen = backend();
  const auto store = [](torch::Tensor& parameter) {
    if (parameter.defined() && parameter.scalar_type() == torch::kFloat32)
      parameter.set_data(parameter.to(torch::kBFloat16));
  };
  const auto modules = module.modules(/*include_self=*/true);
  for (const auto& child : modules) {
    if (auto* linear = dynamic_cast<torch::nn::LinearImpl*>(child.get())) {
      store(linear->weight);
      if (auto* ours = dynamic_cast<LinearImpl*>(linear)) ours->prepared = chosen.prepare_product(ours->weight, ours->bias, {});
    } else if (auto* conv = dynamic_cast<torch::nn::Conv1dImpl*>(child.get())) {
      store(conv->weight);
    } else if (auto* attention = dynamic_cast<MultiheadAttentionImpl*>(child.get())) {
      store(attention->in_proj_weight);
      const int64_t w = attention->options.width();
      const torch::Tensor& weight = attention->in_proj_weight;
      const torch::Tensor& bias = attention->in_proj_bias;
      auto& prepared = attention->prepared_projections;
      prepared[MultiheadAttentionImpl::kQueries] = chosen.prepare_product(weight.narrow(0, 0, w), bias.narrow(0, 0, w), {});
      prepared[MultiheadAttentionImpl::kKeysValues] =
          chosen.prepare_product(weight.narrow(0, w, 2 * w), bias.narrow(0, w, 2 * w), {});
      prepared[MultiheadAttentionImpl::kAll] = chosen.prepare_product(weight, bias, {});
    } else if (auto* residual = dynamic_cast<ResidualTransformerImpl*>(child.get())) {
      residual->prepared_projections.clear();
      for (int64_t j = 0; j < residual->code_embeddings.size(0); ++j)
        if (auto prepared = chosen.prepare_product(residual->output_projection(j), {}, {}))
          residual->prepared_projections.push_back(std::move(prepared));
    } else if (auto* causal = dynamic_cast<CausalConv1dImpl*>(child.get())) {
      causal->prepared = chosen.prepare_product(causal->tap_major_weight(), causal->conv->bias, causal->conv->weight);
    }
  }
  // Blocks after their products: a block's pass is prepared from theirs.
  for (const auto& child : modules)
    if (auto* block = dynamic_cast<PreparableBlock*>(child.get())) {
      const std::optional<BlockParts> parts = block->block_parts();
      block->prepared_block = parts ? chosen.prepare_block(*parts) : nullptr;
    }
}

}  // namespace ms::model
