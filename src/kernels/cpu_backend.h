// The kernel backend: model::Backend (model/nn/backend.h) on this layer's hand-written CPU
// kernels, installed by `kernels: auto | cpu` (kernel_choice.h). Each hook takes its work
// only where this build and this CPU run its kernel, and otherwise declines, so the
// module runs its reference path:
//   products       oneDNN-packed weights (onednn_kernels.h), at most 64 rows on the few-row
//                  kernels (few_row_matmul.h), for bfloat16 products without gradients
//   blocks         a whole pre-norm block on the few-row kernels (few_row_block.h)
//   attention      few_row_attention.h, else oneDNN's three-primitive core
//   layer norm     the one pass of layer_norm_one_pass.h
//   spans          a kernel team for a span of few-row work (kernel_team.h)
//   decoding       top-k, re-masking and the guided draw on raw rows (decoding_kernels.h)
//   dropout        a SplitMix64 mask (fast_dropout.h), in training
//
// Concurrency: what it prepares is immutable once made, and several threads may run one
// prepared model at once. A packed weight's oneDNN primitives (one per row count) and the
// attention core's are cached behind a lock each, so their calls are serialised, not their
// few-row kernels. A kernel team belongs to the thread that opens it; two streams that
// each open one on their own threads run side by side, each with LibTorch's thread count,
// and share the cores (docs/architecture.md, "The kernel backend").
#pragma once
#include <torch/torch.h>

#include <cstdint>
#include <memory>
#include <vector>

#include "src/kernels/kernel_choice.h"
#include "src/kernels/onednn_kernels.h"
#include "src/model/nn/backend.h"

namespace ms::kernels {

class FewRowMatmul;

// The backend of `kernels: auto | cpu`.
const model::Backend& cpu_backend();
// From now on the backend declines `hooks` (kernel_choice.h), and takes every other.
void leave_to_reference(const std::vector<KernelHook>& hooks);

// A weight as the kernel backend prepared it: packed for oneDNN and the few-row kernels.
class CpuProduct final : public model::PreparedProduct {
 public:
  // `parameter`: the parameter the packed weight is, a view of or computed from, whose
  // gradient the products would skip.
  CpuProduct(std::shared_ptr<const PackedMatmul> packed, torch::Tensor parameter);
  torch::Tensor multiply(const torch::Tensor& x, model::Epilogue epilogue) const override;
  torch::Tensor multiply_plus(const torch::Tensor& x, const torch::Tensor& residual) const override;

  // The packed weight where `x` may be multiplied by it: on the CPU, in bfloat16
  // (model/nn/precision.h), with no gradient to record and the parameter unchanged since
  // packing (else a warning, once a process). Null otherwise.
  const PackedMatmul* packed_for(const torch::Tensor& x) const;
  // The few-row kernels for `rows` rows where products of `probe` (a tensor of the rows'
  // type and device) use the packed weight, else null: for passes that keep their rows in
  // their own buffers (few_row_block.h).
  const FewRowMatmul* few_row_kernels(const torch::Tensor& probe, int64_t rows) const;

 private:
  std::shared_ptr<const PackedMatmul> packed_;
  torch::Tensor parameter_;
};

}  // namespace ms::kernels
