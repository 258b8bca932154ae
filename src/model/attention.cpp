#include "src/model/attention.h"

#include <cmath>
#include <limits>

#include "src/model/dropout.h"
#include "src/model/precision.h"

namespace ms::model {

namespace F = torch::nn::functional;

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
  out_proj = register_module("out_proj", torch::nn::Linear(w, w));
  torch::nn::init::zeros_(out_proj->bias);
}

torch::Tensor MultiheadAttentionImpl::split_heads(const torch::Tensor& x) const {
  const int64_t heads = options.heads();
  return x.view({x.size(0), x.size(1), heads, x.size(2) / heads}).transpose(1, 2);
}

KeyValue MultiheadAttentionImpl::project_key_value(const torch::Tensor& context) {
  const int64_t w = options.width();
  auto kv = F::linear(context, in_proj_weight.narrow(0, w, 2 * w), in_proj_bias.narrow(0, w, 2 * w)).chunk(2, -1);
  return {split_heads(kv[0]), split_heads(kv[1])};
}

torch::Tensor MultiheadAttentionImpl::attend(const torch::Tensor& x, const KeyValue& kv, const torch::Tensor& bias) {
  const int64_t w = options.width();
  const int64_t head_dim = w / options.heads();
  torch::Tensor q = split_heads(F::linear(x, in_proj_weight.narrow(0, 0, w), in_proj_bias.narrow(0, 0, w)));
  torch::Tensor scores = torch::matmul(q, kv.keys.transpose(-2, -1)) / std::sqrt(static_cast<double>(head_dim));
  if (bias.defined()) scores = scores + bias;
  // Softmax statistics in float32 under bfloat16 autocast (model/precision.h).
  torch::Tensor weights = torch::softmax(at_least_float32(scores), -1);
  weights = fast_dropout(weights, options.dropout(), is_training());
  torch::Tensor out = torch::matmul(weights, kv.values).transpose(1, 2).reshape({x.size(0), x.size(1), w});
  return out_proj(out);
}

torch::Tensor MultiheadAttentionImpl::forward(const torch::Tensor& x, const torch::Tensor& context,
                                              const torch::Tensor& bias) {
  return attend(x, project_key_value(context), bias);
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
