// CLIP's text tower (Radford et al. 2021): token + positional embeddings,
// pre-norm residual blocks with causal self-attention and a QuickGELU MLP, a final
// LayerNorm, and `text_projection` applied to the state at the end token. The same
// architecture at smaller sizes is the project's small trainable text encoder.
//
// Child and parameter names are CLIP's (token_embedding.weight, positional_embedding,
// transformer.resblocks.{i}.{ln_1,attn,ln_2,mlp.c_fc,mlp.c_proj}.*, ln_final.*,
// text_projection), so OpenAI's weights copy over by name (clip_weights.h).
#pragma once
#include <torch/torch.h>

#include <cstdint>
#include <optional>

#include "src/model/nn/attention.h"
#include "src/model/nn/backend.h"
#include "src/model/nn/layer_norm.h"
#include "src/model/nn/linear.h"
#include "src/model/transformer/text_features.h"

namespace ms::text {

// Defaults: ViT-B/32's text tower.
struct TextTransformerOptions {
  TORCH_ARG(int64_t, vocab_size) = 49408;
  TORCH_ARG(int64_t, context_length) = 77;
  TORCH_ARG(int64_t, width) = 512;
  TORCH_ARG(int64_t, layers) = 12;
  TORCH_ARG(int64_t, heads) = 8;
  TORCH_ARG(int64_t, embed_dim) = 512;  // columns of text_projection: the pooled feature's size
};

using model::TextFeatures;

class ClipMlpImpl : public torch::nn::Cloneable<ClipMlpImpl> {
 public:
  explicit ClipMlpImpl(int64_t width);
  void reset() override;
  // c_proj(QuickGELU(c_fc(x))), plus `residual` where given (added inside c_proj).
  torch::Tensor forward(const torch::Tensor& x, const torch::Tensor& residual = {});

  int64_t width;
  model::Linear c_fc{nullptr}, c_proj{nullptr};
};
TORCH_MODULE(ClipMlp);

class ResidualAttentionBlockImpl : public torch::nn::Cloneable<ResidualAttentionBlockImpl>, public model::PreparableBlock {
 public:
  ResidualAttentionBlockImpl(int64_t width, int64_t heads);
  void reset() override;
  std::optional<model::BlockParts> block_parts() override;
  torch::Tensor forward(const torch::Tensor& x, const torch::Tensor& attention_bias);

  int64_t width, heads;
  model::LayerNorm ln_1{nullptr}, ln_2{nullptr};
  model::MultiheadAttention attn{nullptr};
  ClipMlp mlp{nullptr};
};
TORCH_MODULE(ResidualAttentionBlock);

// CLIP's `transformer` child: holds the `resblocks` list.
class ClipBlocksImpl : public torch::nn::Cloneable<ClipBlocksImpl> {
 public:
  ClipBlocksImpl(int64_t width, int64_t layers, int64_t heads);
  void reset() override;

  int64_t width, layers, heads;
  torch::nn::ModuleList resblocks{nullptr};
};
TORCH_MODULE(ClipBlocks);

class TextTransformerImpl : public torch::nn::Cloneable<TextTransformerImpl> {
 public:
  explicit TextTransformerImpl(TextTransformerOptions options);
  void reset() override;

  // `ids` (B, L) int64 with L <= context_length, each row [start, ..., end, pad...];
  // `end_positions` (B) int64: index of each row's end token. The causal mask makes
  // every kept state independent of the padding and of L, so a batch is run only as
  // long as its longest caption.
  TextFeatures forward(const torch::Tensor& ids, const torch::Tensor& end_positions);

  TextTransformerOptions options;
  torch::nn::Embedding token_embedding{nullptr};
  torch::Tensor positional_embedding;  // (context_length, width)
  ClipBlocks transformer{nullptr};
  model::LayerNorm ln_final{nullptr};
  torch::Tensor text_projection;  // (width, embed_dim)
};
TORCH_MODULE(TextTransformer);

}  // namespace ms::text
