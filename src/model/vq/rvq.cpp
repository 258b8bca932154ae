#include "src/model/vq/rvq.h"

#include <ATen/CPUGeneratorImpl.h>

#include "src/model/nn/precision.h"

namespace ms::model {

ResidualVQImpl::ResidualVQImpl(ResidualVQOptions options_) : options(std::move(options_)) { reset(); }

void ResidualVQImpl::reset() {
  const int64_t layers = options.num_quantizers(), size = options.codebook_size(), dim = options.code_dim();
  TORCH_CHECK(layers > 0 && size > 0 && dim > 0, "ResidualVQ: num_quantizers, codebook_size, code_dim must be positive");
  // Random codes until the first training batch replaces them, so an untrained model
  // still spreads its tokens over the codebook.
  const torch::Tensor initial_codes = torch::randn({layers, size, dim});
  if (options.codebook_mode() == CodebookMode::kLoss)
    codebooks_ = register_parameter("codebooks", initial_codes);
  else
    codebooks_ = register_buffer("codebooks", initial_codes);
  cluster_sizes_ = register_buffer("cluster_sizes", torch::zeros({layers, size}));
  embed_sums_ = register_buffer("embed_sums", initial_codes.clone());
  initialised_ = register_buffer("initialised", torch::zeros({layers}, torch::kBool));
  known_initialised_.assign(static_cast<size_t>(layers), false);
  gathered_.assign(static_cast<size_t>(layers), {});
  replacements_.assign(static_cast<size_t>(layers), {});
}

bool ResidualVQImpl::layer_initialised(int64_t layer) const {
  if (!known_initialised_[layer]) known_initialised_[layer] = initialised_[layer].item<bool>();
  return known_initialised_[layer];
}

int64_t ResidualVQImpl::sample_active_layers() const {
  // Drawn on a CPU generator: no device synchronisation.
  c10::optional<at::Generator> generator;
  if (agreement_.step_seed) generator = at::detail::createCPUGenerator(*agreement_.step_seed);
  const double p = options.quantizer_dropout_prob();
  if (p > 0.0 && torch::rand({1}, generator).item<double>() < p)
    return 1 + torch::randint(options.num_quantizers(), {1}, generator).item<int64_t>();
  return options.num_quantizers();
}

torch::Tensor ResidualVQImpl::nearest_codes(int64_t layer, const torch::Tensor& vectors) const {
  const torch::Tensor book = codebooks_[layer].detach();
  // ||x||^2 is the same for every code and cannot change the argmin: left out.
  const torch::Tensor distances = book.pow(2).sum(1).unsqueeze(0) - 2.0 * torch::matmul(vectors, book.t());
  return distances.argmin(1);
}

torch::Tensor ResidualVQImpl::sample_rows(const torch::Tensor& vectors, bool distinct) const {
  const int64_t rows = vectors.size(0), wanted = options.codebook_size();
  const auto index_options = torch::TensorOptions().dtype(torch::kLong).device(vectors.device());
  const torch::Tensor chosen = distinct && rows >= wanted ? torch::randperm(rows, index_options).narrow(0, 0, wanted)
                                                          : torch::randint(rows, {wanted}, index_options);
  return vectors.index_select(0, chosen);
}

void ResidualVQImpl::initialise_layer(int64_t layer, const torch::Tensor& vectors) {
  torch::NoGradGuard no_grad;
  // Only the first rank draws, so every rank's random stream stays that of its micro-batch.
  std::vector<torch::Tensor> chosen = {agreement_.first_rank ? sample_rows(vectors, /*distinct=*/true)
                                                             : torch::zeros_like(codebooks_[layer])};
  if (agreement_.from_first) agreement_.from_first(chosen);
  codebooks_[layer].copy_(chosen[0]);
  // As if each code had been assigned its own vector once: count 1, sum = the vector.
  cluster_sizes_[layer].fill_(1.0);
  embed_sums_[layer].copy_(chosen[0]);
  initialised_[layer].fill_(true);
  known_initialised_[layer] = true;
}

CodeStatistics ResidualVQImpl::code_statistics(const torch::Tensor& codes, const torch::Tensor& vectors) const {
  // One-hot products rather than index_add_: deterministic on CUDA as well.
  const torch::Tensor assignment = torch::one_hot(codes, options.codebook_size()).to(vectors.scalar_type());
  return {assignment.sum(0), torch::matmul(assignment.t(), vectors)};
}

void ResidualVQImpl::gather(int64_t layer, const CodeStatistics& statistics, const torch::Tensor& vectors) {
  CodeStatistics& total = gathered_[static_cast<size_t>(layer)];
  if (!total.counts.defined()) {
    total = {statistics.counts.clone(), statistics.sums.clone()};
    replacements_[static_cast<size_t>(layer)] =
        agreement_.first_rank ? sample_rows(vectors, /*distinct=*/false) : torch::zeros_like(codebooks_[layer]);
  } else {
    total.counts.add_(statistics.counts);
    total.sums.add_(statistics.sums);
  }
}

void ResidualVQImpl::update_codebooks() {
  std::vector<int64_t> layers;
  std::vector<torch::Tensor> statistics, replacements;
  for (int64_t layer = 0; layer < options.num_quantizers(); ++layer) {
    const CodeStatistics& gathered = gathered_[static_cast<size_t>(layer)];
    if (!gathered.counts.defined()) continue;
    layers.push_back(layer);
    statistics.push_back(gathered.counts);
    statistics.push_back(gathered.sums);
    replacements.push_back(replacements_[static_cast<size_t>(layer)]);
  }
  if (layers.empty()) return;
  // Every rank gathered the same layers: quantizer dropout is drawn once per step.
  if (agreement_.sum) agreement_.sum(statistics);
  if (agreement_.from_first) agreement_.from_first(replacements);
  for (size_t i = 0; i < layers.size(); ++i)
    update_codebook(layers[i], {statistics[2 * i], statistics[2 * i + 1]}, replacements[i]);
  gathered_.assign(gathered_.size(), {});
  replacements_.assign(replacements_.size(), {});
}

void ResidualVQImpl::update_codebook(int64_t layer, const CodeStatistics& statistics, const torch::Tensor& replacements) {
  torch::NoGradGuard no_grad;
  const double decay = options.ema_decay();
  torch::Tensor counts = cluster_sizes_[layer];
  torch::Tensor sums = embed_sums_[layer];
  torch::Tensor book = codebooks_[layer];
  counts.mul_(decay).add_(statistics.counts, 1.0 - decay);
  sums.mul_(decay).add_(statistics.sums, 1.0 - decay);
  if (options.codebook_mode() == CodebookMode::kEma) {
    const double epsilon = options.laplace_epsilon();
    const torch::Tensor total = counts.sum();
    const torch::Tensor smoothed = (counts + epsilon) / (total + options.codebook_size() * epsilon) * total;
    book.copy_(sums / smoothed.unsqueeze(1));
  }
  // Dead codes (in both modes: the EMA counts are kept either way) restart at a vector
  // of the step's first batch, with the statistics of having been assigned it once. A
  // reset code that attracts at least one vector in the next step then stays alive.
  const torch::Tensor dead = counts < options.dead_code_threshold();
  book.copy_(torch::where(dead.unsqueeze(1), replacements, book));
  sums.copy_(torch::where(dead.unsqueeze(1), replacements, sums));
  counts.masked_fill_(dead, 1.0);
}

ResidualVQOutput ResidualVQImpl::forward(const torch::Tensor& encoded) {
  // Distances, code statistics and losses in float32 under any autocast.
  const Float32Scope float32;
  const torch::Tensor latents = at_least_float32(encoded);
  const int64_t dim = options.code_dim();
  TORCH_CHECK(latents.dim() == 3 && latents.size(2) == dim, "ResidualVQ: expected (B, T, ", dim, "), got ",
              latents.sizes());
  const int64_t batch = latents.size(0), frames = latents.size(1);
  const bool training = is_training();
  const int64_t active = training ? sample_active_layers() : options.num_quantizers();

  torch::Tensor residual = latents.reshape({-1, dim});  // keeps the encoder's gradient
  const double mask_fraction = training ? options.code_mask_fraction() : 0.0;
  torch::Tensor decoder_sum = torch::zeros_like(residual).detach();
  std::vector<torch::Tensor> layer_codes, decoder_codes, commit_terms, codebook_terms, perplexities, used;
  for (int64_t layer = 0; layer < active; ++layer) {
    const torch::Tensor target = residual.detach();
    if (training && !layer_initialised(layer)) initialise_layer(layer, target);
    const torch::Tensor codes = nearest_codes(layer, target);
    // Gathered from the live codebook: in loss mode the codebook loss trains it.
    const torch::Tensor code_vectors = codebooks_[layer].index_select(0, codes);
    commit_terms.push_back(torch::mse_loss(residual, code_vectors.detach()));
    if (options.codebook_mode() == CodebookMode::kLoss) codebook_terms.push_back(torch::mse_loss(target, code_vectors));
    // Code masking corrupts only what the decoder sees; residuals, losses and statistics
    // follow the true codes. Gathered before this layer's update, like the true codes.
    const torch::Tensor shown_codes = mask_fraction > 0.0 ? replace_with_random_codes(codes, mask_fraction) : codes;
    decoder_sum = decoder_sum + (mask_fraction > 0.0 ? codebooks_[layer].index_select(0, shown_codes) : code_vectors).detach();

    const CodeStatistics statistics = code_statistics(codes, target);
    const torch::Tensor probabilities = statistics.counts / statistics.counts.sum();
    perplexities.push_back(torch::exp(-(probabilities * torch::log(probabilities + 1e-10)).sum()));
    used.push_back((statistics.counts > 0).sum());
    if (training) gather(layer, statistics, target);

    residual = residual - code_vectors.detach();
    layer_codes.push_back(codes.view({batch, frames}));
    decoder_codes.push_back(shown_codes.view({batch, frames}));
  }

  ResidualVQOutput out;
  out.active_layers = active;
  out.indices = torch::stack(layer_codes, 1);
  out.decoder_indices = mask_fraction > 0.0 ? torch::stack(decoder_codes, 1) : out.indices;
  out.quantized = latents + (decoder_sum.view({batch, frames, dim}) - latents).detach();
  out.commit_loss = options.commitment_weight() * torch::stack(commit_terms).mean();
  out.codebook_loss =
      codebook_terms.empty() ? torch::scalar_tensor(0.0, latents.options()) : torch::stack(codebook_terms).mean();
  out.perplexity = torch::stack(perplexities);
  out.used_codes = torch::stack(used);
  return out;
}

torch::Tensor ResidualVQImpl::quantize(const torch::Tensor& encoded) {
  const Float32Scope float32;
  const torch::Tensor latents = at_least_float32(encoded);
  const int64_t dim = options.code_dim();
  TORCH_CHECK(latents.dim() == 3 && latents.size(2) == dim, "ResidualVQ::quantize: expected (B, T, ", dim, "), got ",
              latents.sizes());
  torch::NoGradGuard no_grad;
  torch::Tensor residual = latents.reshape({-1, dim});
  std::vector<torch::Tensor> layer_codes;
  for (int64_t layer = 0; layer < options.num_quantizers(); ++layer) {
    const torch::Tensor codes = nearest_codes(layer, residual);
    residual = residual - codebooks_[layer].index_select(0, codes);
    layer_codes.push_back(codes.view({latents.size(0), latents.size(1)}));
  }
  return torch::stack(layer_codes, 1);
}

torch::Tensor ResidualVQImpl::dequantize(const torch::Tensor& indices) {
  TORCH_CHECK(indices.dim() == 3 && indices.scalar_type() == torch::kLong, "ResidualVQ::dequantize: expected int64 (B, q, T), got ",
              indices.sizes(), " ", indices.scalar_type());
  const int64_t layers = indices.size(1), size = options.codebook_size(), dim = options.code_dim();
  TORCH_CHECK(layers >= 1 && layers <= options.num_quantizers(), "ResidualVQ::dequantize: ", layers,
              " layers given, the quantiser has ", options.num_quantizers());
  // One gather over all layers: layer k's codes live at rows k·K .. k·K + K − 1.
  const torch::Tensor offsets =
      (torch::arange(layers, indices.options()) * size).view({1, layers, 1});
  const torch::Tensor rows = (indices + offsets).reshape({-1});
  const torch::Tensor vectors =
      codebooks_.narrow(0, 0, layers).reshape({layers * size, dim}).index_select(0, rows);
  return vectors.view({indices.size(0), layers, indices.size(2), dim}).sum(1);
}

torch::Tensor ResidualVQImpl::replace_with_random_codes(const torch::Tensor& indices, double fraction) {
  const torch::Tensor replace =
      torch::rand(indices.sizes(), torch::TensorOptions().device(indices.device())) < fraction;
  const torch::Tensor random_codes = torch::randint(options.codebook_size(), indices.sizes(), indices.options());
  return torch::where(replace, random_codes, indices);
}

}  // namespace ms::model
