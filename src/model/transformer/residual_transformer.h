// The residual transformer (paper §3.3; MoMask's residual transformer): predicts RVQ layer k in 1..Q-1 at every position
// in parallel from the sum of the embeddings of layers 0..k-1, a learned indicator of k,
// and the text. Memory positions also see their layer-k codes (they are given).
//
// Weight sharing: one tensor `code_embeddings` (Q, K, width) holds, for each layer j,
// the input embedding of layer-j codes and the output projection that predicts layer j
// (logits = h · E_j^T), as the field does.
#pragma once
#include <torch/torch.h>

#include <memory>
#include <vector>

#include "src/model/transformer/conditioned_transformer.h"
#include "src/model/nn/linear.h"

namespace ms::model {

class ResidualTransformerImpl : public torch::nn::Cloneable<ResidualTransformerImpl> {
 public:
  explicit ResidualTransformerImpl(ResidualTransformerOptions options);
  void reset() override;

  // `codes` (B, Q, L): every layer known so far (layers >= k are ignored at target
  // positions); `layers` (B) int64 in [1, Q); `padding` (B, L) bool. -> (B, L, K) logits
  // of layer `layers[b]`.
  torch::Tensor forward(const torch::Tensor& codes, const torch::Tensor& layers, const torch::Tensor& memory_lengths,
                        const torch::Tensor& padding, const TextContext& text);
  // The same with the backbone's layout of `memory_lengths` and `padding`.
  torch::Tensor forward_with_layout(const torch::Tensor& codes, const torch::Tensor& layers,
                                    const torch::Tensor& memory_lengths, const SequenceLayout& layout,
                                    const TextContext& text);

  // (B, L, width): at each position the sum of its codes' input embeddings of the layers
  // below `layers[b]`, and of layer `layers[b]` too on memory positions (i < memory_lengths[b]).
  torch::Tensor summed_embeddings(const torch::Tensor& codes, const torch::Tensor& layers,
                                  const torch::Tensor& memory_lengths);

  // The input embedding of layer-j codes, which is also the output projection of layer j.
  torch::Tensor input_embedding(int64_t layer) { return code_embeddings[layer]; }
  torch::Tensor output_projection(int64_t layer) { return code_embeddings[layer]; }

  // logits[b, i, c] = states[b, i] · E_{layers[b]}[c]: one product per layer present,
  // over that layer's samples.
  torch::Tensor project_to_codes(const torch::Tensor& states, const torch::Tensor& layers);

  ResidualTransformerOptions options;
  torch::Tensor code_embeddings;                 // (Q, K, width)
  torch::nn::Embedding layer_embedding{nullptr};  // (Q, width), rows 1..Q-1 used
  ConditionedTransformer backbone{nullptr};
  Linear head{nullptr};               // states -> the code-embedding space
  // Each layer's output projection as the backend prepared it (inference_weights.h), or
  // empty: a pass whose rows all predict one layer, as decoding's do, then multiplies by
  // it instead of gathering and casting a copy of the embeddings on every pass.
  std::vector<std::shared_ptr<const PreparedProduct>> prepared_projections;
};
TORCH_MODULE(ResidualTransformer);

}  // namespace ms::model
