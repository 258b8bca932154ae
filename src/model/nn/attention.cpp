#include "src/model/nn/attention.h"

#include <cmath>
#include <limits>
#include <memory>
#include <vector>

#include "src/model/nn/backend.h"
#include "src/model/nn/dropout.h"
#include "src/model/nn/precision.h"
#include "src/util/libtorch_compat.h"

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
  prepared_projections = {};
}

double MultiheadAttentionImpl::scale() const {
  return 1.0 / std::sqrt(static_cast<double>(options.width() / options.heads()));
}

torch::Tensor MultiheadAttentionImpl::project(const torch::Tensor& x, Rows rows) {
  if (const auto& prepared = prepared_projections[rows])
    if (torch::Tensor y = prepared->multiply(x, Epilogue::kNone); y.defined()) return y;
  if (rows == kAll) return linear_on_rows(x, in_proj_weight, in_proj_bias);
  const int64_t w = options.width(), first = rows == kQueries ? 0 : w, count = rows == kQueries ? w : 2 * w;
  return linear_on_rows(x, in_proj_weight.narrow(0, first, count), in_proj_bias.narrow(0, first, count));
}

torch::Tensor MultiheadAttentionImpl::heads_of(const torch::Tensor& projected, int64_t parts) const {
  const int64_t b = projected.size(0), t = projected.size(1), heads = options.heads();
  return projected.view({b, t, parts, heads, options.width() / heads}).permute({2, 0, 3, 1, 4});
}

KeyValue MultiheadAttentionImpl::project_key_value(const torch::Tensor& context) {
  // Contiguous, so that the products of every later attend() read them in place; unbind
  // rather than indexing (here and in forward): its backward stacks the parts' gradients
  // once, where each index's backward zero-fills a copy of the whole.
  const std::vector<torch::Tensor> kv = heads_of(project(context, kKeysValues), 2).contiguous().unbind(0);
  return {kv[0], kv[1]};
}

torch::Tensor MultiheadAttentionImpl::combine(const torch::Tensor& q, const KeyValue& kv, const torch::Tensor& bias,
                                              const torch::Tensor& residual) {
  const int64_t b = q.size(0), t = q.size(2), s = kv.keys.size(2), w = options.width(), heads = options.heads();
  const double scale = this->scale();
  const auto project_out = [&](const torch::Tensor& merged) {
    return residual.defined() ? out_proj->forward_plus(merged, residual) : out_proj(merged);
  };
  const auto as_batch = [&](const torch::Tensor& x) { return x.reshape({b * heads, x.size(2), w / heads}); };
  const auto merge_heads = [&](const torch::Tensor& y) { return y.view({b, heads, t, w / heads}).transpose(1, 2).reshape({b, t, w}); };
  // (B · heads, T or 1, S): a copy where the bias is broadcast, so made only on the paths that read it.
  const auto bias3 = [&] {
    return bias.defined() ? bias.expand({b, heads, bias.size(-2), s}).reshape({b * heads, bias.size(-2), s}) : torch::Tensor();
  };
  const bool dropout_active = is_training() && options.dropout() > 0;
  const bool records_gradient = torch::GradMode::is_enabled() && (q.requires_grad() || in_proj_weight.requires_grad());
  if (!dropout_active && !records_gradient)
    if (const torch::Tensor merged = backend().attend(q, kv, bias, scale); merged.defined()) return project_out(merged);
  // LibTorch's own fused attention where it has one (2.1 on), else the products below;
  // the products also for bfloat16 and half on the CPU, where LibTorch 2.6's fused
  // attention measured slower than they (docs/performance.md, "Tried and not kept").
  const bool reduced_on_cpu = q.is_cpu() && (q.scalar_type() == torch::kBFloat16 || q.scalar_type() == torch::kHalf);
  if (!reduced_on_cpu)
    if (const torch::Tensor fused =
            compat::fused_attention(q, kv.keys, kv.values, bias, dropout_active ? options.dropout() : 0.0, scale);
        fused.defined())
      return project_out(fused.transpose(1, 2).reshape({b, t, w}));
  const torch::Tensor keys_t = as_batch(kv.keys).transpose(1, 2);
  // One product adds the mask while it scales.
  const torch::Tensor scores = bias.defined() ? torch::baddbmm(bias3(), as_batch(q), keys_t, /*beta=*/1.0, /*alpha=*/scale)
                                              : torch::bmm(as_batch(q), keys_t) * scale;
  // Softmax statistics in float32 under bfloat16 autocast (model/nn/precision.h).
  torch::Tensor weights = torch::softmax(at_least_float32(scores), -1);
  weights = model::dropout(weights, options.dropout(), is_training());
  return project_out(merge_heads(torch::bmm(weights, as_batch(kv.values))));
}

torch::Tensor MultiheadAttentionImpl::attend(const torch::Tensor& x, const KeyValue& kv, const torch::Tensor& bias,
                                             const torch::Tensor& residual) {
  return combine(heads_of(project(x, kQueries), 1).select(0, 0), kv, bias, residual);
}

torch::Tensor MultiheadAttentionImpl::forward(const torch::Tensor& x, const torch::Tensor& context,
                                              const torch::Tensor& bias, const torch::Tensor& residual) {
  if (!context.is_same(x)) return attend(x, project_key_value(context), bias, residual);
  const std::vector<torch::Tensor> qkv = heads_of(project(x, kAll), 3).unbind(0);
  return combine(qkv[0], {qkv[1], qkv[2]}, bias, residual);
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
