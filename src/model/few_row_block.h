// A pre-norm transformer block's inference pass with every norm, product and attention on
// the few-row kernels (few_row_matmul.h, few_row_attention.h) and its rows in the pass's
// own buffers: x += self_attention(norm_self(x)); x += cross_attention(norm_cross(x)) where
// given; x += down(activation(up(norm_ffn(x)))). Streaming's passes are a few dozen rows,
// where LibTorch's cost per operator (about a hundred operators a block through the
// modules' tensor paths) was as large as the arithmetic. The mask and residual
// transformers' blocks (conditioned_transformer.h) and CLIP's (text/text_transformer.h) run
// on it; it gives the bits of their tensor paths in inference, which run the same kernels.
#pragma once
#include <torch/torch.h>

#include "src/model/attention.h"
#include "src/model/layer_norm.h"
#include "src/model/linear.h"

namespace ms::model {

struct FewRowBlock {
  LayerNormImpl* norm_self;
  MultiheadAttentionImpl* self_attention;
  torch::Tensor self_bias;  // broadcastable to (B, heads, T, T), or undefined
  // Cross-attention to a projected context, or all null.
  LayerNormImpl* norm_cross = nullptr;
  MultiheadAttentionImpl* cross_attention = nullptr;
  const KeyValue* cross = nullptr;
  torch::Tensor cross_bias;  // broadcastable to (B, heads, T, S), or undefined
  LayerNormImpl* norm_ffn = nullptr;
  LinearImpl* up = nullptr;
  Epilogue activation = Epilogue::kGelu;
  LinearImpl* down = nullptr;
};

// The block's output for `x` (B, T, W) float32, or undefined where those kernels do not
// take it (gradients recorded, float32 products, more rows than the kernels take, a CPU
// without AVX-512 BF16): the caller then runs its tensor path.
torch::Tensor run_on_few_row_kernels(const FewRowBlock& block, const torch::Tensor& x);

}  // namespace ms::model
