// Tensors seen as the few-row attention kernels read them (few_row_attention.h): the
// additive bias and the heads' rows through their strides.
#pragma once
#include <torch/torch.h>

#include "src/kernels/few_row_attention.h"
#include "src/model/nn/attention.h"

namespace ms::kernels {

// `bias` broadcastable to (B, heads, T, S) as the kernels read it: float32, its keys
// contiguous (`values` holds it); undefined for none.
struct KernelBias {
  torch::Tensor values;
  HeadBias view{};
  const HeadBias* get() const { return values.defined() ? &view : nullptr; }
};
KernelBias kernel_bias(const torch::Tensor& bias, const FewRowAttentionShape& shape);

// `x` (B, heads, rows, D), D contiguous, bfloat16.
HeadRows head_rows(const torch::Tensor& x);

// The heads' outputs merged, (B, T, W) bfloat16, from the kernels reading `q`
// (B, heads, T, W / heads) and the keys and values through their strides; undefined where
// the kernels do not take the shape.
torch::Tensor few_row_attention_merged(const torch::Tensor& q, const model::KeyValue& kv, const torch::Tensor& bias,
                                       double scale);

}  // namespace ms::kernels
