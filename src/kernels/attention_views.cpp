#include "src/kernels/attention_views.h"

#include "src/kernels/onednn_kernels.h"

namespace ms::kernels {

KernelBias kernel_bias(const torch::Tensor& bias, const FewRowAttentionShape& shape) {
  KernelBias kernel;
  if (!bias.defined()) return kernel;
  kernel.values = bias.to(torch::kFloat).expand({shape.batch, shape.heads, shape.queries, shape.keys});
  if (kernel.values.stride(3) != 1) kernel.values = kernel.values.contiguous();
  kernel.view = {kernel.values.data_ptr<float>(), kernel.values.stride(0), kernel.values.stride(1), kernel.values.stride(2)};
  return kernel;
}

HeadRows head_rows(const torch::Tensor& x) {
  return {reinterpret_cast<const uint16_t*>(x.data_ptr()), x.stride(0), x.stride(1), x.stride(2)};
}

torch::Tensor few_row_attention_merged(const torch::Tensor& q, const model::KeyValue& kv, const torch::Tensor& bias,
                                       double scale) {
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

}  // namespace ms::kernels
