#include "src/model/residual_transformer.h"

namespace ms::model {

ResidualTransformerImpl::ResidualTransformerImpl(ResidualTransformerOptions options_) : options(std::move(options_)) {
  reset();
}

void ResidualTransformerImpl::reset() {
  packed_projections_.clear();
  const int64_t w = options.backbone().width(), q = options.num_quantizers();
  TORCH_CHECK(q >= 2, "a residual transformer needs at least 2 RVQ layers, got ", q);
  TORCH_CHECK(options.codebook_size() >= 2, "a residual transformer needs the tokenizer's codebook size, got ",
              options.codebook_size());
  code_embeddings = register_parameter("code_embeddings", torch::randn({q, options.codebook_size(), w}) * 0.02);
  layer_embedding = register_module("layer_embedding", torch::nn::Embedding(q, w));
  {
    torch::NoGradGuard no_grad;
    layer_embedding->weight.normal_(0.0, 0.02);
  }
  backbone = register_module("backbone", ConditionedTransformer(options.backbone()));
  head = register_module("head", Linear(w, w));
}

torch::Tensor ResidualTransformerImpl::forward(const torch::Tensor& codes, const torch::Tensor& layers,
                                               const torch::Tensor& memory_lengths, const torch::Tensor& padding,
                                               const TextContext& text) {
  const int64_t b = codes.size(0), q = codes.size(1), length = codes.size(2);
  // (B, Q, L, W): every layer's embedding, then keep layers < k (<= k on memory positions).
  const torch::Tensor layer_index = torch::arange(q, codes.options()).view({1, q, 1});
  const torch::Tensor embedded = code_embeddings.index({layer_index, codes.clamp(0, options.codebook_size() - 1)});
  const torch::Tensor memory = torch::arange(length, codes.options()).unsqueeze(0).lt(memory_lengths.unsqueeze(1));
  const torch::Tensor limit = layers.view({b, 1, 1}) + memory.unsqueeze(1).to(torch::kInt64);
  const torch::Tensor keep = layer_index.lt(limit).unsqueeze(-1).to(embedded.scalar_type());
  const torch::Tensor input = (embedded * keep).sum(1) + layer_embedding(layers).unsqueeze(1);
  const torch::Tensor states = head(backbone(input, memory_lengths, padding, text));
  // logits[b, i, c] = states[b, i] · E_{k_b}[c]
  // Every layer's packed projection is a view of code_embeddings, so the first one says
  // whether all of them may be used.
  if (!packed_projections_.empty() && packed_for(packed_projections_[0], states, code_embeddings)) {
    const int64_t k = layers[0].item<int64_t>();  // on the CPU: no device to wait for
    if (layers.eq(k).all().item<bool>()) return (*packed_projections_.at(k))(states);
  }
  return torch::bmm(states, code_embeddings.index_select(0, layers).transpose(1, 2));
}

void ResidualTransformerImpl::pack_for_inference() {
  packed_projections_.clear();
  for (int64_t j = 0; j < code_embeddings.size(0); ++j)
    if (auto packed = PackedMatmul::for_inference(output_projection(j), torch::Tensor()))
      packed_projections_.push_back(std::move(packed));
}

}  // namespace ms::model
