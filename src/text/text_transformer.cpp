#include "src/text/text_transformer.h"

#include <cmath>

#include "src/model/nn/precision.h"

namespace ms::text {

ClipMlpImpl::ClipMlpImpl(int64_t width_) : width(width_) { reset(); }

void ClipMlpImpl::reset() {
  c_fc = register_module("c_fc", model::Linear(width, 4 * width));
  c_proj = register_module("c_proj", model::Linear(4 * width, width));
}

torch::Tensor ClipMlpImpl::forward(const torch::Tensor& x, const torch::Tensor& residual) {
  const torch::Tensor hidden = c_fc->forward_through(x, model::Epilogue::kQuickGelu);  // as CLIP was trained
  return residual.defined() ? c_proj->forward_plus(hidden, residual) : c_proj(hidden);
}

ResidualAttentionBlockImpl::ResidualAttentionBlockImpl(int64_t width_, int64_t heads_)
    : width(width_), heads(heads_) {
  reset();
}

void ResidualAttentionBlockImpl::reset() {
  ln_1 = register_module("ln_1", model::LayerNorm(torch::nn::LayerNormOptions({width})));
  attn = register_module("attn", model::MultiheadAttention(model::AttentionOptions(width, heads)));
  ln_2 = register_module("ln_2", model::LayerNorm(torch::nn::LayerNormOptions({width})));
  mlp = register_module("mlp", ClipMlp(width));
  prepared_block.reset();
}

std::optional<model::BlockParts> ResidualAttentionBlockImpl::block_parts() {
  model::BlockParts parts;
  parts.norm_self = ln_1.get();
  parts.self_attention = attn.get();
  parts.norm_ffn = ln_2.get();
  parts.up = mlp->c_fc.get();
  parts.activation = model::Epilogue::kQuickGelu;
  parts.down = mlp->c_proj.get();
  return parts;
}

torch::Tensor ResidualAttentionBlockImpl::forward(const torch::Tensor& x, const torch::Tensor& attention_bias) {
  // CLIP's blocks have no dropout: each residual add runs inside the product that ends its
  // branch (Linear::forward_plus), and each norm feeds products only; in inference all on
  // the backend's block pass where it takes it.
  if (prepared_block)
    if (torch::Tensor y = prepared_block->run(x, attention_bias, nullptr, {}); y.defined()) return y;
  const torch::Tensor h = ln_1->forward_for_products(x);
  const torch::Tensor y = attn(h, h, attention_bias, x);
  return mlp(ln_2->forward_for_products(y), y);
}

ClipBlocksImpl::ClipBlocksImpl(int64_t width_, int64_t layers_, int64_t heads_)
    : width(width_), layers(layers_), heads(heads_) {
  reset();
}

void ClipBlocksImpl::reset() {
  resblocks = register_module("resblocks", torch::nn::ModuleList());
  for (int64_t i = 0; i < layers; ++i) resblocks->push_back(ResidualAttentionBlock(width, heads));
}

TextTransformerImpl::TextTransformerImpl(TextTransformerOptions options_) : options(options_) { reset(); }

void TextTransformerImpl::reset() {
  const int64_t w = options.width();
  token_embedding = register_module("token_embedding", torch::nn::Embedding(options.vocab_size(), w));
  positional_embedding = register_parameter("positional_embedding", torch::empty({options.context_length(), w}));
  transformer = register_module("transformer", ClipBlocks(w, options.layers(), options.heads()));
  ln_final = register_module("ln_final", model::LayerNorm(torch::nn::LayerNormOptions({w})));
  text_projection = register_parameter("text_projection", torch::empty({w, options.embed_dim()}));

  // CLIP's initialize_parameters(), so a small encoder trained from scratch starts as CLIP did.
  torch::NoGradGuard no_grad;
  torch::nn::init::normal_(token_embedding->weight, 0.0, 0.02);
  torch::nn::init::normal_(positional_embedding, 0.0, 0.01);
  const double proj_std = std::pow(w, -0.5) * std::pow(2.0 * options.layers(), -0.5);
  const double attn_std = std::pow(w, -0.5), fc_std = std::pow(2.0 * w, -0.5);
  for (const auto& child : *transformer->resblocks) {
    auto block = child->as<ResidualAttentionBlockImpl>();
    torch::nn::init::normal_(block->attn->in_proj_weight, 0.0, attn_std);
    torch::nn::init::normal_(block->attn->out_proj->weight, 0.0, proj_std);
    torch::nn::init::normal_(block->mlp->c_fc->weight, 0.0, fc_std);
    torch::nn::init::normal_(block->mlp->c_proj->weight, 0.0, proj_std);
  }
  torch::nn::init::normal_(text_projection, 0.0, attn_std);
}

TextFeatures TextTransformerImpl::forward(const torch::Tensor& ids, const torch::Tensor& end_positions) {
  const int64_t length = ids.size(1);
  TORCH_CHECK(length <= options.context_length(), "text of ", length, " tokens exceeds the context of ",
              options.context_length());
  torch::Tensor x = token_embedding(ids) + positional_embedding.narrow(0, 0, length);
  const torch::Tensor bias = model::causal_bias(length, x.options());
  for (const auto& child : *transformer->resblocks) x = child->as<ResidualAttentionBlockImpl>()->forward(x, bias);
  x = ln_final(x);

  const torch::Tensor rows = torch::arange(ids.size(0), end_positions.options());
  TextFeatures out;
  {
    // A row per caption by the (width, embed) weight, in float32 outside autocast:
    // bfloat16 autocast would cast the whole weight on every call for one row a caption.
    const c10::impl::ExcludeDispatchKeyGuard float32(c10::DispatchKey::AutocastCPU);
    out.pooled = torch::matmul(model::at_least_float32(x.index({rows, end_positions})),
                               model::at_least_float32(text_projection));
  }
  out.tokens = x;
  out.padding_mask = torch::arange(length, end_positions.options()).unsqueeze(0) > end_positions.unsqueeze(1);
  return out;
}

}  // namespace ms::text
