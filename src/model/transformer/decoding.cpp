#include "src/model/transformer/decoding.h"

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <cstring>
#include <functional>
#include <tuple>
#include <vector>

#include "src/model/nn/backend.h"
#include "src/model/nn/precision.h"
#include "src/model/transformer/text_features.h"


namespace ms::model {

namespace {

// Rank of each entry of `scores` within its row, 0 = lowest.
torch::Tensor ranks(const torch::Tensor& scores) { return scores.argsort(/*dim=*/1, /*descending=*/false).argsort(1, false); }

int64_t kept_count(const SamplingOptions& options, int64_t codes) {
  return options.top_k_fraction > 0
             ? std::max<int64_t>(1, static_cast<int64_t>(std::ceil(options.top_k_fraction * codes)))
             : codes;
}

TextFeatures repeat_twice(const TextFeatures& f) {
  return {torch::cat({f.pooled, f.pooled}), torch::cat({f.tokens, f.tokens}),
          torch::cat({f.padding_mask, f.padding_mask})};
}

}  // namespace

torch::Tensor log_minus_log_uniform(at::IntArrayRef sizes) {
  return torch::rand(sizes).clamp_(1e-20, 1.0).log_().neg_().log_();
}

torch::Tensor lowest_scored(const torch::Tensor& scores, const torch::Tensor& count, const torch::Tensor& target) {
  if (torch::Tensor chosen = backend().lowest_scored(scores, count, target); chosen.defined()) return chosen;
  return ranks(scores).lt(count) & target;
}

MaskedTokens corrupt_for_training(const torch::Tensor& ids, const torch::Tensor& target_mask, int64_t codebook_size,
                                  int64_t mask_id) {
  const auto float_options = torch::TensorOptions().device(ids.device());
  const int64_t b = ids.size(0), length = ids.size(1);
  const torch::Tensor targets = target_mask.sum(1);
  const torch::Tensor ratio = torch::cos(M_PI / 2 * torch::rand({b}, float_options));
  const torch::Tensor count = torch::round(ratio * targets).clamp_min(1);
  // Random order among target positions; non-targets rank last.
  const torch::Tensor order = ranks(torch::rand({b, length}, float_options).masked_fill(~target_mask, 2.0));
  const torch::Tensor chosen = order.lt(count.unsqueeze(1)) & target_mask;
  const torch::Tensor draw = torch::rand({b, length}, float_options);
  const torch::Tensor random_codes = torch::randint(codebook_size, {b, length}, ids.options());
  torch::Tensor input = torch::where(chosen & draw.lt(0.8), torch::full_like(ids, mask_id), ids);
  input = torch::where(chosen & draw.ge(0.8) & draw.lt(0.9), random_codes, input);
  return {input, chosen};
}

torch::Tensor guided(const torch::Tensor& conditional_logits, const torch::Tensor& unconditional_logits, double scale) {
  // Sampling works in float32 whatever precision the transformer ran in.
  const torch::Tensor conditional = at_least_float32(conditional_logits);
  if (scale == 1.0) return conditional;
  const torch::Tensor unconditional = at_least_float32(unconditional_logits);
  return unconditional + scale * (conditional - unconditional);
}

torch::Tensor sample_codes(const torch::Tensor& logits_in, const SamplingOptions& options) {
  const torch::Tensor logits = at_least_float32(logits_in);
  const int64_t codes = logits.size(-1), k = kept_count(options, codes);
  // Draw among the k largest logits only (unsorted: the order does not matter), then map
  // back to codes: the same distribution as masking the others to -inf, with the noise
  // and the softmax over k entries instead of all of them; on the CPU the k are found by
  // top_k_rows.
  // Where logits tie at the k-th value, exactly k of them are kept.
  torch::Tensor kept = logits, index;
  if (k < codes) {
    std::vector<int64_t> sizes = logits.sizes().vec();
    sizes.back() = k;
    if (auto top = backend().top_k(logits.reshape({-1, codes}), k)) {
      kept = top->first.view(sizes);
      index = top->second.view(sizes);
    } else {
      std::tie(kept, index) = logits.topk(k, -1, /*largest=*/true, /*sorted=*/false);
    }
  }
  const double temperature = std::max(options.temperature, 1e-10);
  torch::Tensor drawn;
  if (options.gumbel) {
    drawn = (kept / temperature - log_minus_log_uniform(kept.sizes())).argmax(-1, /*keepdim=*/true);
  } else {
    const torch::Tensor probs = torch::softmax(kept / temperature, -1);
    std::vector<int64_t> sizes = probs.sizes().vec();
    sizes.back() = 1;
    drawn = torch::multinomial(probs.reshape({-1, probs.size(-1)}), 1).view(sizes);
  }
  return (index.defined() ? index.gather(-1, drawn) : drawn).squeeze(-1);
}

GuidedDraw draw_guided_codes(const torch::Tensor& both, double scale, const SamplingOptions& options,
                             const torch::Tensor& needed, const torch::Tensor& current, bool with_confidence) {
  const int64_t b = needed.size(0);
  TORCH_CHECK(both.dim() == 3 && needed.dim() == 2 && both.size(0) == 2 * b && both.size(1) == needed.size(1) &&
                  current.sizes() == needed.sizes(),
              "draw_guided_codes: logits (2B, L, K) for positions (B, L), got ", both.sizes(), " for ", needed.sizes(),
              " and codes ", current.sizes());
  if (options.gumbel)
    if (auto drawn = backend().draw_guided_codes(both, scale, options.temperature, kept_count(options, both.size(2)),
                                                 needed, current, with_confidence))
      return {drawn->first, drawn->second};
  const torch::Tensor logits = guided(both.narrow(0, 0, b), both.narrow(0, b, b), scale);
  const torch::Tensor drawn = sample_codes(logits, options);
  GuidedDraw draw{torch::where(needed, drawn, current), {}};
  if (with_confidence)
    draw.confidence = torch::softmax(logits, -1).gather(-1, drawn.unsqueeze(-1)).squeeze(-1).masked_fill(~needed, 0.0);
  return draw;
}

TextContext guidance_context(ConditionedTransformer& backbone, const TextFeatures& text) {
  const int64_t b = text.pooled.size(0);
  const torch::Tensor drop =
      torch::cat({torch::zeros({b}, torch::kBool), torch::ones({b}, torch::kBool)}).to(text.pooled.device());
  TextContext context;
  backend().run_span(text.tokens, 2 * b * text.tokens.size(1),
                   [&] { context = backbone->encode_text(repeat_twice(text), drop); });
  return context;
}

torch::Tensor decode_base_layer(MaskTransformer& model, const TextContext& text, const torch::Tensor& memory,
                                const torch::Tensor& target_lengths, const GenerationOptions& options) {
  const int64_t b = target_lengths.size(0), m = memory.size(1);
  const auto long_options = target_lengths.options();
  const TokenLayout tokens =
      TokenLayout::of(torch::full({b}, m, long_options), target_lengths, model->options.backbone().compression());
  const int64_t length = tokens.length();
  const torch::Tensor& target = tokens.target;
  torch::Tensor ids = torch::full({b, length}, model->options.pad_id(), long_options);
  ids.narrow(1, 0, m).copy_(memory);
  // The first iteration masks every target position, which holds [MASK] or a code from
  // then on: the positions the model reads as padding (ids == [PAD]) stay those after the
  // target, and one layout serves every pass.
  const SequenceLayout layout = model->backbone->layout(torch::cat({tokens.memory_lengths, tokens.memory_lengths}),
                                                        torch::cat({tokens.padding, tokens.padding}));
  // MoMask's schedule: at iteration t, round(cos(π p / 2) · n) positions masked, at least
  // 1, at progress p = t / (M - 1) (its linspace(0, 1, M): 0 for M = 1, all masked).
  std::vector<float> cosines;
  for (int64_t t = 0; t < options.iterations; ++t)
    cosines.push_back(static_cast<float>(
        std::cos(M_PI / 2 * (options.iterations == 1 ? 0.0 : static_cast<double>(t) / (options.iterations - 1)))));
  const torch::Tensor counts =
      torch::round(torch::tensor(cosines).to(ids.device()).view({-1, 1, 1}) *
                   target_lengths.to(torch::kFloat).view({1, b, 1}))
          .clamp_min(1);  // (M, B, 1)
  // Scores of positions that may be (re-)masked; everything else is pinned high.
  const double pinned = 1e5;
  torch::Tensor scores = torch::zeros({b, length}, torch::TensorOptions().device(ids.device())).masked_fill(~target, pinned);
  backend().run_span(layout.added, 2 * b * length, [&] {
    for (int64_t t = 0; t < options.iterations; ++t) {
      const torch::Tensor masked = lowest_scored(scores, counts[t], target);
      ids = ids.masked_fill(masked, model->options.mask_id());
      const torch::Tensor both = model->forward_with_layout(torch::cat({ids, ids}), layout, text);
      const GuidedDraw draw = draw_guided_codes(both, options.mask_guidance, options.sampling, masked, ids,
                                                /*with_confidence=*/true);
      ids = draw.codes;
      scores = draw.confidence.masked_fill(~masked, pinned);
    }
  });
  return ids;
}

torch::Tensor decode_residual_layers(ResidualTransformer& model, const TextContext& text, torch::Tensor codes,
                                     const TokenLayout& tokens, const GenerationOptions& options) {
  const int64_t b = codes.size(0), q = codes.size(1);
  const torch::Tensor memory_lengths_2 = torch::cat({tokens.memory_lengths, tokens.memory_lengths});
  const SequenceLayout layout = model->backbone->layout(memory_lengths_2, torch::cat({tokens.padding, tokens.padding}));
  backend().run_span(layout.added, 2 * b * codes.size(2), [&] {
    for (int64_t k = 1; k < q; ++k) {
      const torch::Tensor layers = torch::full({2 * b}, k, codes.options());
      const torch::Tensor both =
          model->forward_with_layout(torch::cat({codes, codes}), layers, memory_lengths_2, layout, text);
      const torch::Tensor current = codes.select(1, k);
      current.copy_(
          draw_guided_codes(both, options.residual_guidance, options.sampling, tokens.target, current, false).codes);
    }
  });
  return codes;
}

}  // namespace ms::model
