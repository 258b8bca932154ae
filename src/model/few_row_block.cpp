#include "src/model/few_row_block.h"

#include <vector>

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
  std::vector<uint16_t> h(static_cast<size_t>(rows * w)), hidden(static_cast<size_t>(rows * block.up->weight.size(0)));
  const float* input = x.data_ptr<float>();
  block.norm_self->normalise_rows(input, rows, h.data());
  if (!block.self_attention->add_on_few_row_kernels(x, h.data(), b, t, nullptr, block.self_bias, input, stream)) return {};
  if (block.cross) {
    block.norm_cross->normalise_rows(stream, rows, h.data());
    if (!block.cross_attention->add_on_few_row_kernels(x, h.data(), b, t, block.cross, block.cross_bias, stream, stream))
      return {};
  }
  block.norm_ffn->normalise_rows(stream, rows, h.data());
  const KernelClock clock;
  up->multiply(h.data(), rows, block.activation, hidden.data());
  down->multiply_plus(hidden.data(), rows, stream, stream);
  return y;
}

}  // namespace ms::model
