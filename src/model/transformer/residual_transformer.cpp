#include "src/model/transformer/residual_transformer.h"

#include <algorithm>

namespace ms::model {

ResidualTransformerImpl::ResidualTransformerImpl(ResidualTransformerOptions options_) : options(std::move(options_)) {
  reset();
}

void ResidualTransformerImpl::reset() {
  prepared_projections.clear();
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
  return forward_with_layout(codes, layers, memory_lengths, backbone->layout(memory_lengths, padding), text);
}

namespace {

// summed_embeddings on the CPU without gradients: each position's rows added in the bag's
// order, straight from the table, in place of the bag and the operators around it (the
// same bits; the bag stays for training).
torch::Tensor summed_rows(const torch::Tensor& table, const torch::Tensor& codes_in, const torch::Tensor& layers_in,
                          const torch::Tensor& memory_lengths_in) {
  const int64_t b = codes_in.size(0), q = codes_in.size(1), length = codes_in.size(2), k = table.size(1), w = table.size(2);
  const torch::Tensor codes = codes_in.to(torch::kInt64).contiguous(), layers = layers_in.to(torch::kInt64).contiguous(),
                      memory_lengths = memory_lengths_in.to(torch::kInt64).contiguous();
  torch::Tensor summed = torch::zeros({b, length, w}, table.options());
  const float* rows = table.data_ptr<float>();
  const int64_t *code_at = codes.data_ptr<int64_t>(), *layer = layers.data_ptr<int64_t>(),
                *memory = memory_lengths.data_ptr<int64_t>();
  float* out = summed.data_ptr<float>();
  for (int64_t s = 0; s < b; ++s)
    for (int64_t i = 0; i < length; ++i) {
      const int64_t limit = layer[s] + (i < memory[s] ? 1 : 0);
      float* sum = out + (s * length + i) * w;
      for (int64_t j = 0; j < std::min(limit, q); ++j) {
        const int64_t code = std::clamp<int64_t>(code_at[(s * q + j) * length + i], 0, k - 1);
        const float* row = rows + (j * k + code) * w;
        for (int64_t c = 0; c < w; ++c) sum[c] += row[c];
      }
    }
  return summed;
}

}  // namespace

torch::Tensor ResidualTransformerImpl::summed_embeddings(const torch::Tensor& codes, const torch::Tensor& layers,
                                                         const torch::Tensor& memory_lengths) {
  if (codes.is_cpu() && code_embeddings.is_cpu() && code_embeddings.scalar_type() == torch::kFloat &&
      code_embeddings.is_contiguous() && !(torch::GradMode::is_enabled() && code_embeddings.requires_grad()))
    return summed_rows(code_embeddings, codes, layers, memory_lengths);
  const int64_t b = codes.size(0), q = codes.size(1), length = codes.size(2), k = options.codebook_size();
  // Position (b, i) sums the embeddings of its layers < k (<= k on memory positions): one
  // embedding bag of Q codes per position, each weighted 1 or 0, whose gradient adds
  // B · L · Q rows into the table. Gathering the (B, Q, L, W) embeddings, masking and
  // summing them is far slower forward and backward (the backward is an index_put).
  const torch::Tensor layer_index = torch::arange(q, codes.options()).view({1, q, 1});
  const torch::Tensor memory = torch::arange(length, codes.options()).unsqueeze(0).lt(memory_lengths.unsqueeze(1));
  const torch::Tensor limit = layers.view({b, 1, 1}) + memory.unsqueeze(1).to(torch::kInt64);
  const torch::Tensor rows = (codes.clamp(0, k - 1) + layer_index * k).transpose(1, 2).reshape({-1});
  const torch::Tensor kept = layer_index.lt(limit).transpose(1, 2).reshape({-1}).to(code_embeddings.scalar_type());
  const torch::Tensor bags = torch::arange(0, b * length * q, q, codes.options());
  const torch::Tensor summed = std::get<0>(torch::embedding_bag(code_embeddings.view({q * k, -1}), rows, bags,
                                                                /*scale_grad_by_freq=*/false, /*mode=sum*/ 0,
                                                                /*sparse=*/false, kept));
  return summed.view({b, length, -1});
}

torch::Tensor ResidualTransformerImpl::forward_with_layout(const torch::Tensor& codes, const torch::Tensor& layers,
                                                           const torch::Tensor& memory_lengths,
                                                           const SequenceLayout& layout, const TextContext& text) {
  const torch::Tensor input = summed_embeddings(codes, layers, memory_lengths) + layer_embedding(layers).unsqueeze(1);
  return project_to_codes(head(backbone->forward_with_layout(input, layout, text)), layers);
}

torch::Tensor ResidualTransformerImpl::project_to_codes(const torch::Tensor& states, const torch::Tensor& layers) {
  const int64_t q = code_embeddings.size(0);
  const torch::Tensor counts = layers.bincount({}, q).cpu();  // on CUDA, one wait a pass
  const auto count = counts.accessor<int64_t, 1>();
  const std::vector<torch::Tensor> tables = code_embeddings.unbind(0);
  for (int64_t j = 0; j < q; ++j)
    if (count[j] == layers.size(0))  // one layer for every sample, as in decoding
    {
      if (static_cast<size_t>(j) < prepared_projections.size())
        if (torch::Tensor y = prepared_projections[j]->multiply(states, Epilogue::kNone); y.defined()) return y;
      return torch::matmul(states, tables[j].t());
    }
  // Samples sorted by layer, a product per layer, then back in order. Gathering each
  // sample's codebook instead, (B, K, W), and adding its gradient back (an index_add)
  // would move a codebook a sample on every step besides the products.
  const torch::Tensor order = layers.argsort();
  const torch::Tensor sorted = states.index_select(0, order);
  std::vector<torch::Tensor> parts;
  for (int64_t j = 0, first = 0; j < q; first += count[j], ++j)
    if (count[j] > 0) parts.push_back(torch::matmul(sorted.narrow(0, first, count[j]), tables[j].t()));
  return torch::cat(parts).index_select(0, order.argsort());
}

}  // namespace ms::model
