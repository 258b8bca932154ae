#include "src/model/few_row_block.h"

#include <memory>

#include "src/model/few_row_matmul.h"

namespace ms::model {

torch::Tensor run_on_few_row_kernels(const FewRowBlock& block, const torch::Tensor& x) {
  if (x.dim() != 3 || x.scalar_type() != torch::kFloat || !x.is_contiguous()) return {};
  const int64_t b = x.size(0), t = x.size(1), w = x.size(2), rows = b * t;
  const FewRowMatmul* up = block.up->few_row_kernels(x, rows);
  const FewRowMatmul* down = block.down->few_row_kernels(x, rows);
  const bool norms = block.norm_self->normalises_in_one_pass(x) && block.norm_ffn->normalises_in_one_pass(x) &&
                     (!block.cross || block.norm_cross->normalises_in_one_pass(x));
  if (rows == 0 || !up || !down || !norms) return {};

  // The residual stream: the first branch's sum with x, then each branch added in place.
  torch::Tensor y = torch::empty_like(x);
  float* stream = y.data_ptr<float>();
  // Uninitialised: each is written before it is read, and zero-filling them showed in a
  // streamed instruction's latency.
  const std::unique_ptr<uint16_t[]> h(new uint16_t[static_cast<size_t>(rows * w)]),
      hidden(new uint16_t[static_cast<size_t>(rows * block.up->weight.size(0))]);
  const float* input = x.data_ptr<float>();
  block.norm_self->normalise_rows(input, rows, h.get());
  if (!block.self_attention->add_on_few_row_kernels(x, h.get(), b, t, nullptr, block.self_bias, input, stream)) return {};
  if (block.cross) {
    block.norm_cross->normalise_rows(stream, rows, h.get());
    if (!block.cross_attention->add_on_few_row_kernels(x, h.get(), b, t, block.cross, block.cross_bias, stream, stream))
      return {};
  }
  block.norm_ffn->normalise_rows(stream, rows, h.get());
  const KernelClock clock;
  up->multiply(h.get(), rows, block.activation, hidden.get());
  down->multiply_plus(hidden.get(), rows, stream, stream);
  return y;
}

}  // namespace ms::model
