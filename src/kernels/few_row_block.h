// A pre-norm transformer block's inference pass with every norm, product and attention on
// the few-row kernels (few_row_matmul.h, few_row_attention.h) and its rows in the pass's
// own buffers: the kernel backend's model::PreparedBlock (model/nn/backend.h). Streaming's
// passes are a few dozen rows, where LibTorch's cost per operator (about a hundred
// operators a block through the modules' tensor paths) was as large as the arithmetic.
// The mask and residual transformers' blocks and CLIP's run on it; it gives the bits of
// their tensor paths in inference on the same backend, which run the same kernels.
#pragma once
#include <torch/torch.h>

#include <memory>

#include "src/kernels/cpu_backend.h"
#include "src/model/nn/attention.h"
#include "src/model/nn/backend.h"

namespace ms::kernels {

class FewRowBlock final : public model::PreparedBlock {
 public:
  // Null where the parts' products were not prepared by the kernel backend. The block
  // reads its modules' norms and attention shapes: it lives as long as they do (the block
  // module keeps it).
  static std::shared_ptr<const FewRowBlock> prepare(const model::BlockParts& parts);

  // The block's output for `x` (B, T, W) float32, or undefined where the kernels do not
  // take it (gradients recorded, float32 products, more rows than they take, a CPU
  // without AVX-512 BF16).
  torch::Tensor run(const torch::Tensor& x, const torch::Tensor& self_bias, const model::KeyValue* cross,
                    const torch::Tensor& cross_bias) const override;

 private:
  struct Attention {
    const model::MultiheadAttentionImpl* module = nullptr;
    std::shared_ptr<const CpuProduct> queries, all, out;
  };
  // out = residual + out_proj(attention(h)): self-attention where `cross` is null.
  bool add_attention(const Attention& attention, const torch::Tensor& probe, const uint16_t* h, int64_t batch,
                     int64_t length, const model::KeyValue* cross, const torch::Tensor& bias, const float* residual,
                     float* out) const;

  model::BlockParts parts_;
  Attention self_, cross_;
  std::shared_ptr<const CpuProduct> up_, down_;
};

}  // namespace ms::kernels
