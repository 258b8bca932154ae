#include "src/kernels/few_row_block.h"

#include <memory>

#include "src/kernels/attention_views.h"
#include "src/kernels/few_row_attention.h"
#include "src/kernels/few_row_matmul.h"
#include "src/kernels/layer_norm_one_pass.h"
#include "src/model/nn/layer_norm.h"
#include "src/model/nn/linear.h"

namespace ms::kernels {

std::shared_ptr<const FewRowBlock> FewRowBlock::prepare(const model::BlockParts& parts) {
  const auto ours = [](const std::shared_ptr<const model::PreparedProduct>& prepared) {
    return std::dynamic_pointer_cast<const CpuProduct>(prepared);
  };
  const auto attention = [&](const model::MultiheadAttentionImpl* module) {
    using Rows = model::MultiheadAttentionImpl::Rows;
    return Attention{module, ours(module->prepared_projections[Rows::kQueries]),
                     ours(module->prepared_projections[Rows::kAll]), ours(module->out_proj->prepared)};
  };
  std::shared_ptr<FewRowBlock> block(new FewRowBlock());
  block->parts_ = parts;
  block->self_ = attention(parts.self_attention);
  if (parts.cross_attention) block->cross_ = attention(parts.cross_attention);
  block->up_ = ours(parts.up->prepared);
  block->down_ = ours(parts.down->prepared);
  const bool prepared = block->self_.all && block->self_.out && block->up_ && block->down_ &&
                        (!parts.cross_attention || (block->cross_.queries && block->cross_.out));
  return prepared ? block : nullptr;
}

torch::Tensor FewRowBlock::run(const torch::Tensor& x, const torch::Tensor& self_bias, const model::KeyValue* cross,
                               const torch::Tensor& cross_bias) const {
  if (x.dim() != 3 || x.scalar_type() != torch::kFloat || !x.is_contiguous()) return {};
  if (cross && !parts_.cross_attention) return {};
  const int64_t b = x.size(0), t = x.size(1), w = x.size(2), rows = b * t;
  const FewRowMatmul* up = up_->few_row_kernels(x, rows);
  const FewRowMatmul* down = down_->few_row_kernels(x, rows);
  const bool norms = normalises_in_one_pass(*parts_.norm_self, x) && normalises_in_one_pass(*parts_.norm_ffn, x) &&
                     (!cross || normalises_in_one_pass(*parts_.norm_cross, x));
  if (rows == 0 || !up || !down || !norms) return {};

  // The residual stream: the first branch's sum with x, then each branch added in place.
  torch::Tensor y = torch::empty_like(x);
  float* stream = y.data_ptr<float>();
  // Uninitialised: each is written before it is read, and zero-filling them showed in a
  // streamed instruction's latency.
  const std::unique_ptr<uint16_t[]> h(new uint16_t[static_cast<size_t>(rows * w)]),
      hidden(new uint16_t[static_cast<size_t>(rows * parts_.up->weight.size(0))]);
  const float* input = x.data_ptr<float>();
  normalise_rows(*parts_.norm_self, input, rows, h.get());
  if (!add_attention(self_, x, h.get(), b, t, nullptr, self_bias, input, stream)) return {};
  if (cross) {
    normalise_rows(*parts_.norm_cross, stream, rows, h.get());
    if (!add_attention(cross_, x, h.get(), b, t, cross, cross_bias, stream, stream)) return {};
  }
  normalise_rows(*parts_.norm_ffn, stream, rows, h.get());
  const KernelClock clock;
  up->multiply(h.get(), rows, parts_.activation, hidden.get());
  down->multiply_plus(hidden.get(), rows, stream, stream);
  return y;
}

bool FewRowBlock::add_attention(const Attention& attention, const torch::Tensor& probe, const uint16_t* h, int64_t batch,
                                int64_t length, const model::KeyValue* cross, const torch::Tensor& bias,
                                const float* residual, float* out) const {
  const int64_t w = attention.module->options.width(), heads = attention.module->options.heads(), rows = batch * length;
  const CpuProduct& projection = cross ? *attention.queries : *attention.all;
  const FewRowMatmul* project_kernels = projection.few_row_kernels(probe, rows);
  const FewRowMatmul* out_kernels = attention.out->few_row_kernels(probe, rows);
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
  project_kernels->multiply(h, rows, model::Epilogue::kNone, projected.get());
  few_row_attention(shape, q, k, v, kernel.get(), static_cast<float>(attention.module->scale()), merged.get());
  out_kernels->multiply_plus(merged.get(), rows, residual, out);
  return true;
}

}  // namespace ms::kernels
