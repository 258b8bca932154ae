#include "src/model/transformer/conditioned_transformer.h"

#include "src/model/transformer/text_features.h"

namespace ms::model {

namespace F = torch::nn::functional;

TransformerBlockImpl::TransformerBlockImpl(TransformerOptions options_) : options(options_) { reset(); }

void TransformerBlockImpl::reset() {
  const int64_t w = options.width();
  const bool adaln = options.condition() == ConditionMode::kAdaLnZero;
  // adaLN-Zero replaces the norms' affine parameters by the text-dependent shift/scale.
  const auto norm = [&] { return LayerNorm(torch::nn::LayerNormOptions({w}).elementwise_affine(!adaln)); };
  const AttentionOptions attention = AttentionOptions(w, options.heads()).dropout(options.dropout());
  norm_self = register_module("norm_self", norm());
  self_attention = register_module("self_attention", MultiheadAttention(attention));
  if (options.condition() == ConditionMode::kCrossAttention) {
    norm_cross = register_module("norm_cross", norm());
    cross_attention = register_module("cross_attention", MultiheadAttention(attention));
  }
  norm_ffn = register_module("norm_ffn", norm());
  ffn = register_module("ffn", torch::nn::Sequential(Linear(w, options.ffn_width()), torch::nn::GELU(),
                                                     Dropout(options.dropout()),
                                                     Linear(options.ffn_width(), w)));
  if (adaln) {
    modulation = register_module("modulation", Linear(w, 6 * w));
    torch::NoGradGuard no_grad;
    modulation->weight.zero_();  // "-Zero": every block starts as the identity
    modulation->bias.zero_();
  }
  dropout = register_module("dropout", Dropout(options.dropout()));
  prepared_block.reset();
}

std::optional<BlockParts> TransformerBlockImpl::block_parts() {
  if (options.condition() == ConditionMode::kAdaLnZero) return std::nullopt;
  BlockParts parts;
  parts.norm_self = norm_self.get();
  parts.self_attention = self_attention.get();
  if (cross_attention) {
    parts.norm_cross = norm_cross.get();
    parts.cross_attention = cross_attention.get();
  }
  parts.norm_ffn = norm_ffn.get();
  parts.up = ffn[0]->as<Linear>();
  parts.activation = Epilogue::kGelu;
  parts.down = ffn[3]->as<Linear>();
  return parts;
}

torch::Tensor TransformerBlockImpl::forward(const torch::Tensor& x_in, const torch::Tensor& self_bias,
                                            const KeyValue* cross, const torch::Tensor& cross_bias,
                                            const torch::Tensor& condition) {
  torch::Tensor x = x_in;
  if (options.condition() == ConditionMode::kAdaLnZero) {
    auto m = modulation(F::silu(condition)).unsqueeze(1).chunk(6, -1);
    torch::Tensor h = norm_self(x) * (1 + m[1]) + m[0];
    x = x + m[2] * dropout(self_attention(h, h, self_bias));
    h = norm_ffn(x) * (1 + m[4]) + m[3];
    return x + m[5] * dropout(feed_forward(h, {}));
  }
  // In evaluation dropout is the identity, and each residual add runs inside the product
  // that ends its branch (Linear::forward_plus). Each norm feeds products only.
  const bool fuse = !is_training();
  if (fuse && prepared_block)
    if (torch::Tensor y = prepared_block->run(x, self_bias, cross, cross_bias); y.defined()) return y;
  const auto add_to_x = [&](const torch::Tensor& branch) { return fuse ? branch : x + dropout(branch); };
  torch::Tensor h = norm_self->forward_for_products(x);
  x = add_to_x(self_attention->forward(h, h, self_bias, fuse ? x : torch::Tensor()));
  if (cross)
    x = add_to_x(cross_attention->attend(norm_cross->forward_for_products(x), *cross, cross_bias,
                                         fuse ? x : torch::Tensor()));
  return add_to_x(feed_forward(norm_ffn->forward_for_products(x), fuse ? x : torch::Tensor()));
}

torch::Tensor TransformerBlockImpl::feed_forward(const torch::Tensor& h, const torch::Tensor& residual) {
  const torch::Tensor hidden = ffn[2]->as<Dropout>()->forward(ffn[0]->as<Linear>()->forward_through(h, Epilogue::kGelu));
  LinearImpl& out = *ffn[3]->as<Linear>();
  return residual.defined() ? out.forward_plus(hidden, residual) : out.forward(hidden);
}

ConditionedTransformerImpl::ConditionedTransformerImpl(TransformerOptions options_) : options(options_) { reset(); }

void ConditionedTransformerImpl::reset() {
  const int64_t w = options.width(), r = options.compression();
  TORCH_CHECK(r >= 1 && options.max_tokens() % r == 0, "max_tokens ", options.max_tokens(),
              " must be a multiple of the compression ", r);
  if (options.condition() == ConditionMode::kCrossAttention) {
    text_token_projection = register_module("text_token_projection", Linear(options.text_width(), w));
    null_token = register_parameter("null_token", torch::randn({options.text_width()}) * 0.02);
  } else {
    text_pooled_projection = register_module("text_pooled_projection", Linear(options.text_pooled_dim(), w));
    null_pooled = register_parameter("null_pooled", torch::randn({options.text_pooled_dim()}) * 0.02);
  }
  if (r > 1) {
    compress = register_module("compress", Linear(r * w, w));
    expand = register_module("expand", Linear(w, r * w));
  }
  // One extra position for the in-context text token.
  position_embedding = register_module("position_embedding", torch::nn::Embedding(options.max_tokens() / r + 1, w));
  segment_embedding = register_module("segment_embedding", torch::nn::Embedding(2, w));
  {
    torch::NoGradGuard no_grad;
    position_embedding->weight.normal_(0.0, 0.02);
    segment_embedding->weight.normal_(0.0, 0.02);
  }
  blocks = register_module("blocks", torch::nn::ModuleList());
  for (int64_t i = 0; i < options.layers(); ++i) blocks->push_back(TransformerBlock(options));
  final_norm = register_module("final_norm", LayerNorm(torch::nn::LayerNormOptions({w})));
}

TextContext ConditionedTransformerImpl::encode_text(const TextFeatures& text, const torch::Tensor& drop) {
  TextContext context;
  const int64_t b = text.pooled.size(0);
  if (options.condition() != ConditionMode::kCrossAttention) {
    torch::Tensor pooled = text.pooled;
    if (drop.defined()) pooled = torch::where(drop.unsqueeze(1), null_pooled.expand_as(pooled), pooled);
    context.pooled = text_pooled_projection(pooled);
    return context;
  }
  torch::Tensor tokens = text.tokens, padding = text.padding_mask;
  if (drop.defined()) {
    // The null condition: one learned token, everything after it hidden.
    const int64_t s = tokens.size(1);
    const torch::Tensor null_tokens =
        torch::cat({null_token.view({1, 1, -1}).expand({b, 1, -1}), torch::zeros({b, s - 1, tokens.size(2)}, tokens.options())}, 1);
    const torch::Tensor null_padding = torch::arange(s, padding.options().dtype(torch::kInt64)).gt(0).unsqueeze(0).expand({b, s});
    tokens = torch::where(drop.view({b, 1, 1}), null_tokens, tokens);
    padding = torch::where(drop.view({b, 1}), null_padding, padding);
  }
  const torch::Tensor projected = text_token_projection(tokens);
  for (const auto& block : *blocks)
    context.cross.push_back(block->as<TransformerBlockImpl>()->cross_attention->project_key_value(projected));
  // In the type of the states of the model's own (non-product) parameters: float32 under
  // bfloat16 autocast, which every attention path takes (the few-row kernels read it as
  // is, converted on every call where it is bfloat16).
  context.cross_bias = padding_bias(padding, position_embedding->weight.scalar_type());
  return context;
}

SequenceLayout ConditionedTransformerImpl::layout(const torch::Tensor& memory_lengths, const torch::Tensor& padding_in) {
  const int64_t b = padding_in.size(0), length = padding_in.size(1), r = options.compression();
  TORCH_CHECK(length % r == 0 && length <= options.max_tokens(), "sequence of ", length,
              " tokens: must be a multiple of ", r, " and at most ", options.max_tokens());
  const torch::Tensor positions = torch::arange(length, memory_lengths.options());
  torch::Tensor segment = positions.unsqueeze(0).ge(memory_lengths.unsqueeze(1)).to(torch::kInt64);
  torch::Tensor padding = padding_in;
  if (r > 1) {
    segment = segment.view({b, length / r, r}).select(2, 0);
    padding = padding.view({b, length / r, r}).all(2);
  }
  SequenceLayout layout;
  layout.added = position_embedding(torch::arange(length / r, segment.options())).unsqueeze(0) + segment_embedding(segment);
  if (options.condition() == ConditionMode::kInContext)
    padding = torch::cat({torch::zeros({b, 1}, padding.options()), padding}, 1);
  // The states the bias is added to have the embeddings' type (their sum with them).
  layout.self_bias = padding_bias(padding, position_embedding->weight.scalar_type());
  return layout;
}

torch::Tensor ConditionedTransformerImpl::forward(const torch::Tensor& embeddings, const torch::Tensor& memory_lengths,
                                                  const torch::Tensor& padding, const TextContext& text) {
  return forward_with_layout(embeddings, layout(memory_lengths, padding), text);
}

torch::Tensor ConditionedTransformerImpl::forward_with_layout(const torch::Tensor& embeddings,
                                                              const SequenceLayout& layout, const TextContext& text) {
  const int64_t b = embeddings.size(0), length = embeddings.size(1), w = options.width(), r = options.compression();
  const int64_t n = layout.added.size(1);
  TORCH_CHECK(length == n * r, "a sequence of ", length, " tokens given the layout of ", n * r);
  torch::Tensor x = (r > 1 ? compress(embeddings.reshape({b, n, r * w})) : embeddings) + layout.added;
  const bool in_context = options.condition() == ConditionMode::kInContext;
  if (in_context) {
    const torch::Tensor text_position =
        torch::full({1}, options.max_tokens() / r, torch::TensorOptions(torch::kInt64).device(x.device()));
    x = torch::cat({(text.pooled + position_embedding(text_position)).unsqueeze(1), x}, 1);
  }
  for (size_t i = 0; i < blocks->size(); ++i)
    x = blocks[i]->as<TransformerBlockImpl>()->forward(x, layout.self_bias, text.cross.empty() ? nullptr : &text.cross[i],
                                                     text.cross_bias, text.pooled);
  x = final_norm->forward_for_products(x);
  if (in_context) x = x.narrow(1, 1, n);
  if (r > 1) x = expand(x).reshape({b, length, w});
  return x;
}

}  // namespace ms::model
