// torch::nn::Linear whose forward pass can run on its weight packed once for bfloat16 CPU
// inference (model/onednn_kernels.h; model/inference_weights.h packs it). The same
// parameters and names, so checkpoints and CLIP weights load unchanged.
#pragma once
#include <torch/torch.h>

#include <memory>

#include "src/model/onednn_kernels.h"

namespace ms::model {

// Whether `x` may be multiplied by a packed copy of `weight`: on the CPU, in bfloat16
// (model/precision.h), and with no gradient to record.
bool uses_packed_weights(const torch::Tensor& x, const torch::Tensor& weight);

// `packed` where `x` may be multiplied by it: uses_packed_weights(x, weight), and its
// parameters unchanged since packing (else a warning, once a process). Null otherwise:
// multiply by the parameters.
const PackedMatmul* packed_for(const std::shared_ptr<const PackedMatmul>& packed, const torch::Tensor& x,
                               const torch::Tensor& weight);

// F::linear on `x` seen as rows (..., K) -> (..., N): LibTorch 1.13 runs a 3-D input as
// matmul and a separate bias add, a 2-D one as one addmm.
torch::Tensor linear_on_rows(const torch::Tensor& x, const torch::Tensor& weight, const torch::Tensor& bias);

class LinearImpl : public torch::nn::LinearImpl {
 public:
  using torch::nn::LinearImpl::LinearImpl;
  torch::Tensor forward(const torch::Tensor& input);
  // epilogue(forward(input)): inside the product where the weight is packed.
  torch::Tensor forward_through(const torch::Tensor& input, Epilogue epilogue);
  // residual + forward(input), in float32 where the product ran in bfloat16: inside the
  // product where the weight is packed.
  torch::Tensor forward_plus(const torch::Tensor& input, const torch::Tensor& residual);
  // Packs the weight as it is now (a later change in place turns the packed copy off).
  // Nothing where PackedMatmul is not available.
  void pack_for_inference();
  // The few-row kernels of the packed weight for `rows` rows where products of `probe`
  // (a tensor of the rows' type and device) use it (packed_for), else null: for inference
  // passes that keep their rows in their own buffers (model/few_row_block.h).
  const FewRowMatmul* few_row_kernels(const torch::Tensor& probe, int64_t rows) const;

 private:
  std::shared_ptr<const PackedMatmul> packed_;
};
TORCH_MODULE(Linear);

}  // namespace ms::model
