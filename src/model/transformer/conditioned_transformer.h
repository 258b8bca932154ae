// The backbone the mask and residual transformers share (paper §3.2-3.3): a pre-norm
// transformer over motion-token embeddings, conditioned on text in one of three ways,
// with optional token compression and a memory segment.
//
//   cross_attention  self-attention, cross-attention over the text token states (padding
//                    masked), FFN (the paper's default)
//   in_context       the pooled text feature is prepended as one extra token (MoMask)
//   adaln_zero       the pooled text feature sets each block's LayerNorm shift/scale and
//                    residual gates, initialised to zero (DiT)
//
// Token compression R: R consecutive embeddings are concatenated and projected to one
// position before the blocks and projected back to R positions after them, so the
// blocks run on L / R positions while every token is still predicted.
//
// Sequences are left-aligned: [memory tokens][target tokens][padding], the memory
// length and the padded length multiples of R. A learned segment embedding tells memory
// (given context from the motion already produced) from target positions.
#pragma once
#include <torch/torch.h>

#include <cstdint>
#include <optional>
#include <string>
#include <vector>

#include "src/model/nn/attention.h"
#include "src/model/nn/backend.h"
#include "src/model/nn/dropout.h"
#include "src/model/nn/layer_norm.h"
#include "src/model/nn/linear.h"
#include "src/model/transformer/text_features.h"
#include "src/model/transformer/transformer_options.h"

namespace ms::model {

// The text a batch is conditioned on, projected once per batch (or once per generated
// segment: the cross-attention keys and values are reused by every decoding iteration).
struct TextContext {
  torch::Tensor pooled;                 // (B, width): projected pooled feature
  std::vector<KeyValue> cross;          // per block (cross_attention only)
  torch::Tensor cross_bias;             // (B, 1, 1, S) hiding padded text tokens
};

// Where a batch's positions stand: the position and segment embeddings added to the
// (compressed) token embeddings, and the bias hiding padded positions from
// self-attention. It depends on the memory lengths and the padding only, so the passes of
// one decoding, which change codes but never those, share one.
struct SequenceLayout {
  torch::Tensor added;      // (B, L / R, width)
  torch::Tensor self_bias;  // (B, 1, 1, L / R), one column more with an in-context text token
};

class TransformerBlockImpl : public torch::nn::Cloneable<TransformerBlockImpl>, public PreparableBlock {
 public:
  explicit TransformerBlockImpl(TransformerOptions options);
  void reset() override;
  std::optional<BlockParts> block_parts() override;
  // `condition`: (B, width) pooled text (adaln_zero) — ignored otherwise.
  torch::Tensor forward(const torch::Tensor& x, const torch::Tensor& self_bias, const KeyValue* cross,
                        const torch::Tensor& cross_bias, const torch::Tensor& condition);

  TransformerOptions options;
  LayerNorm norm_self{nullptr}, norm_cross{nullptr}, norm_ffn{nullptr};
  MultiheadAttention self_attention{nullptr}, cross_attention{nullptr};
  // Linear, GELU, Dropout, Linear (the names checkpoints use); run by feed_forward, which
  // fuses the GELU into the first product.
  torch::nn::Sequential ffn{nullptr};
  Linear modulation{nullptr};  // adaln_zero: pooled -> 6 x width
  Dropout dropout{nullptr};

 private:
  // ffn(h), plus `residual` inside the last product when it is given.
  torch::Tensor feed_forward(const torch::Tensor& h, const torch::Tensor& residual);
};
TORCH_MODULE(TransformerBlock);

class ConditionedTransformerImpl : public torch::nn::Cloneable<ConditionedTransformerImpl> {
 public:
  explicit ConditionedTransformerImpl(TransformerOptions options);
  void reset() override;

  // Text features -> the context the blocks read. `drop` (B) bool, optional: samples
  // whose condition is replaced by the learned null condition (classifier-free guidance).
  TextContext encode_text(const TextFeatures& text, const torch::Tensor& drop = {});

  // `memory_lengths` (B) int64, multiples of R; `padding` (B, L) bool, true = padding,
  // L a multiple of R.
  SequenceLayout layout(const torch::Tensor& memory_lengths, const torch::Tensor& padding);

  // `embeddings` (B, L, width) laid out as `layout` says -> (B, L, width) final states,
  // for the heads' products (bfloat16 where those run in bfloat16).
  torch::Tensor forward_with_layout(const torch::Tensor& embeddings, const SequenceLayout& layout, const TextContext& text);
  torch::Tensor forward(const torch::Tensor& embeddings, const torch::Tensor& memory_lengths,
                        const torch::Tensor& padding, const TextContext& text);

  TransformerOptions options;
  Linear text_token_projection{nullptr}, text_pooled_projection{nullptr};
  torch::Tensor null_pooled, null_token;  // the dropped condition
  Linear compress{nullptr}, expand{nullptr};  // R > 1 only
  torch::nn::Embedding position_embedding{nullptr}, segment_embedding{nullptr};
  torch::nn::ModuleList blocks{nullptr};
  LayerNorm final_norm{nullptr};
};
TORCH_MODULE(ConditionedTransformer);

}  // namespace ms::model
