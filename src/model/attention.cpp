#include "src/model/attention.h"

#include <cmath>
#include <limits>
#include <memory>
#include <vector>

#include "src/model/dropout.h"
#include "src/model/few_row_attention.h"
#include "src/model/few_row_matmul.h"
#include "src/model/precision.h"

namespace ms::model {
namespace {

// 1 / √(head width), as torch.nn.MultiheadAttention scales.
double attention_scale(const AttentionOptions& options) {
  return 1.0 / std::sqrt(static_cast<double>(options.width() / options.heads()));
}

// `bias` broadcastable to (B, heads, T, S) as the few-row kernels read it: float32, its
// keys contiguous (`values` holds it); undefined for none.
struct KernelBias {
  torch::Tensor values;
  HeadBias view{};
  const HeadBias* get() const { return values.defined() ? &view : nullptr; }
};

KernelBias kernel_bias(const torch::Tensor& bias, const FewRowAttentionShape& shape) {
  KernelBias kernel;
  if (!bias.defined()) return kernel;
  kernel.values = bias.to(torch::kFloat).expand({shape.batch, shape.heads, shape.queries, shape.keys});
  if (kernel.values.stride(3) != 1) kernel.values = kernel.values.contiguous();
  kernel.view = {kernel.values.data_ptr<float>(), kernel.values.stride(0), kernel.values.stride(1), kernel.values.stride(2)};
  return kernel;
}

HeadRows head_rows(const torch::Tensor& x) {  // (B, heads, rows, D), D contiguous, bfloat16
  return {reinterpret_cast<const uint16_t*>(x.data_ptr()), x.stride(0), x.stride(1), x.stride(2)};
}

// The heads' outputs merged, (B, T, W) bfloat16, from the few-row kernels
// (model/few_row_attention.h) reading `q` (B, heads, T, W / heads) and the keys and values
// through their strides; undefined where the kernels do not take the shape.
torch::Tensor few_row_attention_merged(const torch::Tensor& q, const KeyValue& kv, const torch::Tensor& bias, double scale) {
  const FewRowAttentionShape shape{q.size(0), q.size(1), q.size(2), kv.keys.size(2), q.size(3)};
  if (!few_row_attention_takes(shape)) return {};
  const auto readable = [](const torch::Tensor& x) {
    return x.scalar_type() == torch::kBFloat16 && x.stride(3) == 1 ? x : x.to(torch::kBFloat16).contiguous();
  };
  const torch::Tensor queries = readable(q), keys = readable(kv.keys), values = readable(kv.values);
  const KernelBias kernel = kernel_bias(bias, shape);
  torch::Tensor out = torch::empty({shape.batch, shape.queries, shape.heads * shape.width}, queries.options());
  const KernelClock clock;
  few_row_attention(shape, head_rows(queries), head_rows(keys), head_rows(values), kernel.get(), static_cast<float>(scale),
                    reinterpret_cast<uint16_t*>(out.data_ptr()));
  return out;
}

}  // namespace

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

bool MultiheadAttentionImpl::add_on_few_row_kernels(const torch::Tensor& probe, const uint16_t* h, int64_t batch,
                                                    int64_t length, const KeyValue* cross, const torch::Tensor& bias,
                                                    const float* residual, float* out) {
  const int64_t w = options.width(), heads = options.heads(), rows = batch * length;
  const PackedMatmul* projection = packed_for(packed_[cross ? kQueries : kAll], probe, in_proj_weight);
  const FewRowMatmul* project_kernels = projection ? projection->few_row_kernels(rows) : nullptr;
  const FewRowMatmul* out_kernels = out_proj->few_row_kernels(probe, rows);
  const bool bfloat16_cross = !cross || (cross->keys.scalar_type() == torch::kBFloat16 && cross->keys.is_contiguous() &&
                                         cross->values.scalar_type() == torch::kBFloat16 && cross->values.is_contiguous() &&
                                         cross->keys.size(0) == batch);
  const FewRowAttentionShape shape{batch, heads, length, cross ? cross->keys.size(2) : length, w / heads};
  if (!project_kernels || !out_kernels || !bfloat16_cross || !few_row_attention_takes(shape)) return false;
  const KernelBias kernel = kernel_bias(bias, shape);
  const int64_t parts = cross ? 1 : 3;
  const std::unique_ptr<uint16_t[]> projected(new uint16_t[static_cast<size_t>(rows * parts * w)]),
      merged(new uint16_t[static_cast<size_t>(rows * w)]);  // uninitialised: each is written before it is read
  // The heads in place in the projection: (B, T, parts, heads, D).
  const HeadRows q{projected.get(), length * parts * w, w / heads, parts * w};
  const HeadRows k = cross ? head_rows(cross->keys) : HeadRows{q.data + w, q.batch_stride, q.head_stride, q.row_stride};
  const HeadRows v = cross ? head_rows(cross->values) : HeadRows{q.data + 2 * w, q.batch_stride, q.head_stride, q.row_stride};
  const KernelClock clock;
  project_kernels->multiply(h, rows, Epilogue::kNone, projected.get());
  few_row_attention(shape, q, k, v, kernel.get(), static_cast<float>(attention_scale(options)),
                    merged.get());
  out_kernels->multiply_plus(merged.get(), rows, residual, out);
  return true;
}

void MultiheadAttentionImpl::pack_for_inference() {
  const int64_t w = options.width();
  packed_[kQueries] = PackedMatmul::for_inference(in_proj_weight.narrow(0, 0, w), in_proj_bias.narrow(0, 0, w));
  packed_[kKeysValues] = PackedMatmul::for_inference(in_proj_weight.narrow(0, w, 2 * w), in_proj_bias.narrow(0, w, 2 * w));
  packed_[kAll] = PackedMatmul::for_inference(in_proj_weight, in_proj_bias);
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
  const double scale = attention_scale(options);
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
  if (PackedMatmul::available() && !dropout_active && uses_packed_weights(q, in_proj_weight)) {
    if (const torch::Tensor merged = few_row_attention_merged(q, kv, bias, scale); merged.defined()) return project_out(merged);
    return project_out(merge_heads(attention_core(as_batch(q), as_batch(kv.keys), as_batch(kv.values), bias3(), scale)));
  }
  const torch::Tensor keys_t = as_batch(kv.keys).transpose(1, 2);
  // One product adds the mask while it scales.
  const torch::Tensor scores = bias.defined() ? torch::baddbmm(bias3(), as_batch(q), keys_t, /*beta=*/1.0, /*alpha=*/scale)
                                              : torch::bmm(as_batch(q), keys_t) * scale;
  // Softmax statistics in float32 under bfloat16 autocast (model/precision.h).
  torch::Tensor weights = torch::softmax(at_least_float32(scores), -1);
  weights = fast_dropout(weights, options.dropout(), is_training());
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
