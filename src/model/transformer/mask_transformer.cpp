#include "src/model/transformer/mask_transformer.h"

namespace ms::model {

MaskTransformerImpl::MaskTransformerImpl(MaskTransformerOptions options_) : options(std::move(options_)) { reset(); }

void MaskTransformerImpl::reset() {
  const int64_t w = options.backbone().width();
  TORCH_CHECK(options.codebook_size() >= 2, "a mask transformer needs the tokenizer's codebook size, got ",
              options.codebook_size());
  token_embedding = register_module("token_embedding", torch::nn::Embedding(options.codebook_size() + 2, w));
  {
    torch::NoGradGuard no_grad;
    token_embedding->weight.normal_(0.0, 0.02);
  }
  backbone = register_module("backbone", ConditionedTransformer(options.backbone()));
  head = register_module("head", Linear(w, options.codebook_size()));
}

torch::Tensor MaskTransformerImpl::forward(const torch::Tensor& ids, const torch::Tensor& memory_lengths,
                                           const TextContext& text) {
  return forward_with_layout(ids, backbone->layout(memory_lengths, ids.eq(options.pad_id())), text);
}

torch::Tensor MaskTransformerImpl::forward_with_layout(const torch::Tensor& ids, const SequenceLayout& layout,
                                                       const TextContext& text) {
  return head(backbone->forward_with_layout(token_embedding(ids), layout, text));
}

}  // namespace ms::model
