// The mask transformer (paper §3.2; MoMask's masked transformer): predicts the base RVQ layer's tokens from a partly
// masked sequence, conditioned on text, with memory tokens in front.
// Input vocabulary: the codebook's K codes, then [MASK] = K and [PAD] = K + 1.
#pragma once
#include <torch/torch.h>

#include "src/model/transformer/conditioned_transformer.h"
#include "src/model/nn/linear.h"

namespace ms::model {

class MaskTransformerImpl : public torch::nn::Cloneable<MaskTransformerImpl> {
 public:
  explicit MaskTransformerImpl(MaskTransformerOptions options);
  void reset() override;

  // `ids` (B, L): memory codes, target codes / [MASK], [PAD]; `memory_lengths` (B).
  // -> logits over the K codes, (B, L, K).
  torch::Tensor forward(const torch::Tensor& ids, const torch::Tensor& memory_lengths, const TextContext& text);
  // The same with the backbone's layout of `ids`' memory lengths and [PAD] positions.
  torch::Tensor forward_with_layout(const torch::Tensor& ids, const SequenceLayout& layout, const TextContext& text);

  MaskTransformerOptions options;
  torch::nn::Embedding token_embedding{nullptr};
  ConditionedTransformer backbone{nullptr};
  Linear head{nullptr};
};
TORCH_MODULE(MaskTransformer);

}  // namespace ms::model
