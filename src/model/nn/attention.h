// Multi-head attention with torch.nn.MultiheadAttention's parameter layout (one packed
// in_proj_weight (3W, W) + in_proj_bias, then out_proj), so CLIP's text tower loads by
// name, and with the key/value projection split out so that a fixed context (the text
// during iterative decoding) is projected once and reused. Self-attention projects
// queries, keys and values in one product.
//
// Layout is batch-first (B, T, W). Masks are additive biases broadcastable to
// (B, heads, T_query, T_key): 0 where attending is allowed, -inf where not.
#pragma once
#include <torch/torch.h>

#include <array>
#include <cstdint>
#include <memory>

#include "src/model/nn/linear.h"

namespace ms::model {

struct AttentionOptions {
  AttentionOptions(int64_t width, int64_t heads) : width_(width), heads_(heads) {}
  TORCH_ARG(int64_t, width);
  TORCH_ARG(int64_t, heads);
  TORCH_ARG(double, dropout) = 0.0;  // on the attention weights, training only
};

// Projected keys and values of a context, (B, heads, T_key, W / heads) each, contiguous.
struct KeyValue {
  torch::Tensor keys, values;
};

class MultiheadAttentionImpl : public torch::nn::Cloneable<MultiheadAttentionImpl> {
 public:
  explicit MultiheadAttentionImpl(AttentionOptions options);
  void reset() override;

  // Queries from `x`, keys and values from `context` (pass `x` itself for self-attention).
  // With `residual` (B, T, W), residual + the attention's output, added inside out_proj's
  // product (Linear::forward_plus).
  torch::Tensor forward(const torch::Tensor& x, const torch::Tensor& context, const torch::Tensor& bias = {},
                        const torch::Tensor& residual = {});
  KeyValue project_key_value(const torch::Tensor& context);
  torch::Tensor attend(const torch::Tensor& x, const KeyValue& key_value, const torch::Tensor& bias = {},
                       const torch::Tensor& residual = {});
  // 1 / √(head width), as torch.nn.MultiheadAttention scales.
  double scale() const;

  AttentionOptions options;
  torch::Tensor in_proj_weight, in_proj_bias;
  Linear out_proj{nullptr};
  // The rows of in_proj a product uses: queries, keys and values, or all three.
  enum Rows { kQueries, kKeysValues, kAll };
  // Those rows as the backend prepared them, by Rows, or null (inference_weights.h).
  std::array<std::shared_ptr<const PreparedProduct>, 3> prepared_projections;

 private:
  torch::Tensor project(const torch::Tensor& x, Rows rows);
  // (B, T, parts · W) -> (parts, B, heads, T, W / heads), a view.
  torch::Tensor heads_of(const torch::Tensor& projected, int64_t parts) const;
  // `queries` (B, heads, T, W / heads) -> out_proj of the merged heads (+ `residual`).
  torch::Tensor combine(const torch::Tensor& queries, const KeyValue& key_value, const torch::Tensor& bias,
                        const torch::Tensor& residual);
};
TORCH_MODULE(MultiheadAttention);

// (T, T) bias letting position i attend to positions <= i.
torch::Tensor causal_bias(int64_t length, const torch::TensorOptions& options);
// (B, S) bool, true = padding -> (B, 1, 1, S) bias hiding the padded keys.
torch::Tensor padding_bias(const torch::Tensor& padding_mask, torch::Dtype dtype);

}  // namespace ms::model
