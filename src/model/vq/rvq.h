// Residual vector quantiser: layer k quantises what layers < k left over; the quantised
// latent is the sum of the layers' codes. Codebooks are learned by EMA (default) or by a
// codebook loss, initialised from the first training batch, with dead codes reset to
// vectors of the current batch. Training extras: quantizer dropout and code masking.
// A training forward gathers its batch's code statistics; update_codebooks() applies
// the gathered statistics once per optimiser step, so a step cut into micro-batches (or
// ranks) updates the codebooks exactly once, from all of them.
//
// Latents are time-major: (B, T, code_dim). Token indices are (B, layers, T), int64.
#pragma once
#include <torch/torch.h>

#include <cstdint>
#include <functional>
#include <optional>
#include <string>
#include <vector>

#include "src/model/vq/tokenizer_options.h"

namespace ms::model {

struct ResidualVQOutput {
  // (B, T, code_dim): the decoder's input. Value: the sum of the active layers' codes
  // (after code masking); gradient: identity to the input latents (straight-through).
  torch::Tensor quantized;
  torch::Tensor indices;          // (B, active_layers, T) nearest codes, layer by layer
  torch::Tensor decoder_indices;  // (B, active_layers, T) codes behind `quantized`
  torch::Tensor commit_loss;      // scalar: weight · mean over layers of ||r_k - sg(q_k)||^2
  torch::Tensor codebook_loss;    // scalar: mean over layers of ||sg(r_k) - q_k||^2; 0 in EMA mode
  torch::Tensor perplexity;       // (active_layers,) exp(entropy) of this batch's code usage
  torch::Tensor used_codes;       // (active_layers,) int64: distinct codes used in this batch
  int64_t active_layers = 0;
};

// One layer's assignment statistics for one batch: what the EMA consumes.
struct CodeStatistics {
  torch::Tensor counts;  // (K,) vectors assigned to each code
  torch::Tensor sums;    // (K, code_dim) sum of those vectors
};

// How the quantiser of a data-parallel step agrees with the other ranks: statistics are
// summed over them, and what is chosen at random from a batch (initial codes, dead-code
// replacements) is chosen by the first rank alone, from its first micro-batch, and taken
// by all. The default is one process.
struct RankAgreement {
  using Reduce = std::function<void(std::vector<torch::Tensor>&)>;
  bool first_rank = true;
  Reduce sum;         // in place, over the ranks; unset: one rank
  Reduce from_first;  // in place, the first rank's tensors; unset: one rank
  // Seeds the quantizer-dropout draw, which every micro-batch of a step shares; unset:
  // the default generator, per forward.
  std::optional<uint64_t> step_seed;
};

class ResidualVQImpl : public torch::nn::Cloneable<ResidualVQImpl> {
 public:
  explicit ResidualVQImpl(ResidualVQOptions options);
  void reset() override;

  // Training mode: initialises untouched layers from this batch, gathers its statistics
  // for update_codebooks(), applies quantizer dropout and code masking. Eval mode: pure
  // nearest-code lookup.
  ResidualVQOutput forward(const torch::Tensor& latents);
  // The EMA update and dead-code resets from the statistics gathered since the last call
  // (in both codebook modes: the counts decide which codes are dead). No-op without any.
  void update_codebooks();

  // All layers, no statistics, no randomness, in any mode.
  torch::Tensor quantize(const torch::Tensor& latents);  // (B, T, d) -> (B, Q, T)
  // (B, q, T) with q <= Q: the first q layers -> (B, T, d).
  torch::Tensor dequantize(const torch::Tensor& indices);
  // Indices of one layer (any shape, or (B, q, T) with one codebook size for all layers):
  // each entry independently, with probability `fraction`, becomes a uniformly random code.
  torch::Tensor replace_with_random_codes(const torch::Tensor& indices, double fraction);

  torch::Tensor codebook(int64_t layer) const { return codebooks_[layer]; }          // (K, d)
  torch::Tensor ema_counts(int64_t layer) const { return cluster_sizes_[layer]; }    // (K,)
  torch::Tensor ema_sums(int64_t layer) const { return embed_sums_[layer]; }         // (K, d)
  bool layer_initialised(int64_t layer) const;
  void set_rank_agreement(RankAgreement agreement) { agreement_ = std::move(agreement); }

  ResidualVQOptions options;

 private:
  int64_t sample_active_layers() const;
  torch::Tensor nearest_codes(int64_t layer, const torch::Tensor& vectors) const;  // (N, d) -> (N,)
  void initialise_layer(int64_t layer, const torch::Tensor& vectors);
  // A batch's statistics for one layer.
  CodeStatistics code_statistics(const torch::Tensor& codes, const torch::Tensor& vectors) const;
  // Adds them to what update_codebooks() applies; the first rank also keeps candidate
  // replacements for dead codes from the step's first batch.
  void gather(int64_t layer, const CodeStatistics& statistics, const torch::Tensor& vectors);
  void update_codebook(int64_t layer, const CodeStatistics& statistics, const torch::Tensor& replacements);
  // K rows of `vectors`, distinct when there are at least K of them.
  torch::Tensor sample_rows(const torch::Tensor& vectors, bool distinct) const;

  torch::Tensor codebooks_;      // (Q, K, d): buffer in EMA mode, parameter in loss mode
  torch::Tensor cluster_sizes_;  // (Q, K) EMA counts
  torch::Tensor embed_sums_;     // (Q, K, d) EMA sums
  torch::Tensor initialised_;    // (Q,) bool, saved with the module
  // Host copy of `initialised_` once a layer is known to be initialised: the check then
  // costs no device synchronisation per batch.
  mutable std::vector<bool> known_initialised_;
  RankAgreement agreement_;
  // Gathered since the last update_codebooks(), per layer (undefined: none yet).
  std::vector<CodeStatistics> gathered_;
  std::vector<torch::Tensor> replacements_;  // (K, d) per layer
};
TORCH_MODULE(ResidualVQ);

}  // namespace ms::model
