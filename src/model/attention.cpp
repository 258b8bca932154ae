#include "src/model/attention.h"

#include <cmath>
#include <limits>

#include "src/model/dropout.h"
#include "src/model/precision.h"

namespace ms::model {

MultiheadAttentionImpl::MultiheadAttentionImpl(AttentionOptions options_) : options(std::move(options_)) {
  reset();
}

void MultiheadAttentionImpl::reset() {
  TORCH_CHECK(options.width() % options.heads() == 0, "attention width ", options.width(),
              " is not divisible by ", options.heads(), " heads");
  const int64_t w = options.width();
  // torch.nn.MultiheadAttention's initialisation: Xavier-uniform packed projection, zero biases.
  in_proj_weight = register_parameter("in_proj_weight", torch::empty({3 * w, w}));
  torch::nn::init::xavier_uniform_(in_proj_weight);
  in_proj_bias = register_parameter("in_proj_bias", torch::zeros({3 * w}));
  out_proj = register_module("out_proj", Linear(w, w));
  torch::nn::init::zeros_(out_proj->bias);
  packed_ = {};
}

torch::Tensor MultiheadAttentionImpl::project(const torch::Tensor& x, Rows rows) {
  if (const PackedMatmul* packed = packed_for(packed_[rows], x, in_proj_weight)) return (*packed)(x);
  if (rows == kAll) return linear_on_rows(x, in_proj_weight, in_proj_bias);
  const int64_t w = options.width(), first = rows == kQueries ? 0 : w, count = rows == kQueries ? w : 2 * w;
  return linear_on_rows(x, in_proj_weight.narrow(0, first, count), in_proj_bias.narrow(0, first, count));
}

void MultiheadAttentionImpl::pack_for_inference() {
  const int64_t w = options.width();
  packed_[kQueries] = PackedMatmul::for_inference(in_proj_weight.narrow(0, 0, w), in_proj_bias.narrow(0, 0, w));
  packed_[kKeysValues] = PackedMatmul::for_inference(in_proj_weight.narrow(0, w, 2 * w), in_proj_bias.narrow(0, w, 2 * w));
  packed_[kAll] = PackedMatmul::for_inference(in_proj_weight, in_proj_bias);
}

torch::Tensor MultiheadAttentionImpl::split_heads(const torch::Tensor& projected, int64_t parts) const {
  const int64_t b = projected.size(0), t = projected.size(1), heads = options.heads();
  const int64_t head_width = options.width() / heads;
  return projected.view({b, t, parts, heads, head_width}).permute({2, 0, 3, 1, 4}).reshape({parts, b * heads, t, head_width});
}

KeyValue MultiheadAttentionImpl::project_key_value(const torch::Tensor& context) {
  // unbind rather than indexing (here and in forward): its backward stacks the parts' gradients
  // once, where each index's backward zero-fills a copy of the whole.
  const std::vector<torch::Tensor> kv = split_heads(project(context, kKeysValues), 2).unbind(0);
  return {kv[0], kv[1]};
}

torch::Tensor MultiheadAttentionImpl::combine(const torch::Tensor& q, const KeyValue& kv, const torch::Tensor& bias,
                                              const torch::Tensor& residual, int64_t b, int64_t t) {
  const int64_t w = options.width(), heads = options.heads(), s = kv.keys.size(1);
  const double scale = 1.0 / std::sqrt(static_cast<double>(w / heads));
  const torch::Tensor bias3 =
      bias.defined() ? bias.expand({b, heads, bias.size(-2), s}).reshape({b * heads, bias.size(-2), s}) : torch::Tensor();
  const auto merge_heads = [&](const torch::Tensor& y) {
    const torch::Tensor merged = y.view({b, heads, t, w / heads}).transpose(1, 2).reshape({b, t, w});
    return residual.defined() ? out_proj->forward_plus(merged, residual) : out_proj(merged);
  };
  const bool dropout_active = is_training() && options.dropout() > 0;
  if (PackedMatmul::available() && !dropout_active && uses_packed_weights(q, in_proj_weight))
    return merge_heads(attention_core(q, kv.keys, kv.values, bias3, scale));
  const torch::Tensor keys_t = kv.keys.transpose(1, 2);
  // One product adds the mask while it scales: (B · heads, T or 1, S).
  const torch::Tensor scores = bias3.defined() ? torch::baddbmm(bias3, q, keys_t, /*beta=*/1.0, /*alpha=*/scale)
                                               : torch::bmm(q, keys_t) * scale;
  // Softmax statistics in float32 under bfloat16 autocast (model/precision.h).
  torch::Tensor weights = torch::softmax(at_least_float32(scores), -1);
  weights = fast_dropout(weights, options.dropout(), is_training());
  return merge_heads(torch::bmm(weights, kv.values));
}

torch::Tensor MultiheadAttentionImpl::attend(const torch::Tensor& x, const KeyValue& kv, const torch::Tensor& bias,
                                             const torch::Tensor& residual) {
  return combine(split_heads(project(x, kQueries), 1)[0], kv, bias, residual, x.size(0), x.size(1));
}

torch::Tensor MultiheadAttentionImpl::forward(const torch::Tensor& x, const torch::Tensor& context,
                                              const torch::Tensor& bias, const torch::Tensor& residual) {
  if (!context.is_same(x)) return attend(x, project_key_value(context), bias, residual);
  const std::vector<torch::Tensor> qkv = split_heads(project(x, kAll), 3).unbind(0);
  return combine(qkv[0], {qkv[1], qkv[2]}, bias, residual, x.size(0), x.size(1));
}

torch::Tensor causal_bias(int64_t length, const torch::TensorOptions& options) {
  return torch::full({length, length}, -std::numeric_limits<float>::infinity(), options).triu(1);
}

torch::Tensor padding_bias(const torch::Tensor& padding_mask, torch::Dtype dtype) {
  auto bias = torch::zeros(padding_mask.sizes(), torch::TensorOptions().dtype(dtype).device(padding_mask.device()));
  bias.masked_fill_(padding_mask, -std::numeric_limits<float>::infinity());
  return bias.unsqueeze(1).unsqueeze(1);
}

}  // namespace ms::model
