// Training corruption and inference decoding for the mask and residual transformers
// (paper §3.2-3.3), after MoMask: cosine masking schedule, 80/10/10 corruption,
// classifier-free guidance with the conditional and unconditional passes batched,
// top-k filtering, Gumbel-max or multinomial sampling, confidence-based re-masking.
// Randomness comes from LibTorch's default generator: seed it for a reproducible run.
#pragma once
#include <torch/torch.h>

#include "src/model/transformer/generation_options.h"
#include "src/model/transformer/mask_transformer.h"
#include "src/model/transformer/residual_transformer.h"
#include "src/model/transformer/token_layout.h"

namespace ms::model {

// Mask-transformer training input: of the target positions (the non-memory, non-pad
// positions) round(cos(π u / 2) · n), u ~ U(0, 1), at least 1, are chosen; of those 80 %
// become [MASK], 10 % a random code, 10 % stay. `loss_mask` marks the chosen positions.
struct MaskedTokens {
  torch::Tensor input;      // (B, L)
  torch::Tensor loss_mask;  // (B, L) bool
};
MaskedTokens corrupt_for_training(const torch::Tensor& ids, const torch::Tensor& target_mask, int64_t codebook_size,
                                  int64_t mask_id);

// uncond + scale · (cond − uncond) in float32; scale 1 gives the conditional logits exactly.
torch::Tensor guided(const torch::Tensor& conditional, const torch::Tensor& unconditional, double scale);
// log(-log(u)), u ~ U(0, 1) clamped to [1e-20, 1], from LibTorch's generator: minus the
// Gumbel noise of `sizes` draws, as sample_codes draws it (and a backend's draw alike).
torch::Tensor log_minus_log_uniform(at::IntArrayRef sizes);
// Codes drawn from (B, L, K) logits.
torch::Tensor sample_codes(const torch::Tensor& logits, const SamplingOptions& options);

// One decoding step's draw from a guided pass's logits `both` (2B, L, K), B conditional
// rows then B unconditional: at each `needed` (B, L) position a code drawn by
// sample_codes from guided(conditional, unconditional, scale), `current` (B, L) kept
// elsewhere; with `with_confidence`, the drawn code's probability under the softmax of
// the guided logits there (0 elsewhere), which the mask transformer re-masks by.
struct GuidedDraw {
  torch::Tensor codes;       // (B, L) int64
  torch::Tensor confidence;  // (B, L) float32, or undefined
};
GuidedDraw draw_guided_codes(const torch::Tensor& both, double scale, const SamplingOptions& options,
                             const torch::Tensor& needed, const torch::Tensor& current, bool with_confidence);

// Of each row of `scores` (B, L), the `count` (B, 1) lowest, and of those the `target`
// (B, L) ones: the positions a mask-transformer iteration (re-)masks, where the scores of
// the others are pinned high. Among scores tied at the count-th lowest, the first in the
// row (on the CPU by a partial sort of each row, in place of the two argsorts of a rank
// and the operators around them).
torch::Tensor lowest_scored(const torch::Tensor& scores, const torch::Tensor& count, const torch::Tensor& target);

// The batch for guided decoding: B conditional then B unconditional contexts.
TextContext guidance_context(ConditionedTransformer& backbone, const TextFeatures& text);

// Base-layer codes after `memory` (B, M) for `target_lengths` (B) tokens: (B, L) with the
// memory in front, the target after it and [PAD] beyond, L a multiple of R. The memory
// is never changed. `text` from guidance_context (2B rows).
torch::Tensor decode_base_layer(MaskTransformer& model, const TextContext& text, const torch::Tensor& memory,
                                const torch::Tensor& target_lengths, const GenerationOptions& options);

// Layers 1..Q-1 for `codes` (B, Q, L) laid out as `layout` (L its length), whose layer 0
// is filled (memory positions: every layer); the layout's target positions are filled.
// Returns the filled codes.
torch::Tensor decode_residual_layers(ResidualTransformer& model, const TextContext& text, torch::Tensor codes,
                                     const TokenLayout& layout, const GenerationOptions& options);

}  // namespace ms::model
