#include "src/model/decoding.h"

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <cstring>
#include <functional>
#include <tuple>
#include <vector>

#include "src/model/few_row_matmul.h"
#include "src/model/kernel_choice.h"
#include "src/model/kernel_team.h"
#include "src/model/precision.h"
#include "src/model/text_features.h"

#if defined(__x86_64__)
#include "src/model/avx512_math.h"
#endif

namespace ms::model {

namespace {

// Rank of each entry of `scores` within its row, 0 = lowest.
torch::Tensor ranks(const torch::Tensor& scores) { return scores.argsort(/*dim=*/1, /*descending=*/false).argsort(1, false); }

// Float32 values as unsigned keys in the same order: the sign bit set on non-negative
// values, every bit inverted on negative ones.
uint32_t order_key(float value) {
  uint32_t bits;
  std::memcpy(&bits, &value, sizeof bits);
  return bits ^ (static_cast<uint32_t>(-static_cast<int32_t>(bits >> 31)) | 0x80000000u);
}

// The k largest of n floats, for one row after another: their indices in index order;
// among entries tied at the k-th largest value, the first. LibTorch's CPU topk is an
// nth_element whose comparisons mispredict on fresh logits (a loop over one tensor again
// and again flatters it: time it on fresh ones). Here the k-th largest key is found by a
// histogram of each key's top 11 bits, then an nth_element among the few keys of its
// bucket, and the kept entries are gathered without data-dependent branches.
class LargestK {
 public:
  explicit LargestK(int64_t n)
      : keys_(static_cast<size_t>(n)), bucket_(static_cast<size_t>(n)), kept_(static_cast<size_t>(n)), count_(2048) {}

  // The indices of the k largest of `row` (n values), 1 <= k <= n.
  const int64_t* select(const float* row, int64_t k) {
    const auto n = static_cast<int64_t>(keys_.size());
    for (int64_t i = 0; i < n; ++i) keys_[i] = order_key(row[i]);
    std::fill(count_.begin(), count_.end(), 0);
    for (int64_t i = 0; i < n; ++i) ++count_[keys_[i] >> 21];
    uint32_t digit = 2047;
    int64_t rank = k;  // the wanted key's rank, from the top, within the keys of `digit`
    while (count_[digit] < rank) rank -= count_[digit--];
    int64_t in_bucket = 0;
    for (int64_t i = 0; i < n; ++i) {
      bucket_[in_bucket] = keys_[i];
      in_bucket += (keys_[i] >> 21) == digit;
    }
    const auto first = bucket_.begin(), last = first + in_bucket;
    std::nth_element(first, first + (rank - 1), last, std::greater<uint32_t>());
    const uint32_t threshold = first[rank - 1];
    // Above the threshold: k - rank in higher buckets, and the bucket's keys greater than it.
    int64_t above = k - rank;
    for (auto it = first; it != last; ++it) above += *it > threshold;
    int64_t ties_left = k - above, taken = 0;
    for (int64_t i = 0; i < n; ++i) {  // kept_ is written at taken <= k < n
      const bool tie = keys_[i] == threshold;
      kept_[taken] = i;
      taken += (keys_[i] > threshold) | (tie & (ties_left > 0));
      ties_left -= tie;
    }
    return kept_.data();
  }

 private:
  std::vector<uint32_t> keys_, bucket_;
  std::vector<int64_t> kept_;
  std::vector<int32_t> count_;
};

// The k largest entries of each row of a CPU float32 (rows, n), as (values, indices)
// (rows, k) in index order.
std::tuple<torch::Tensor, torch::Tensor> top_k_rows(const torch::Tensor& logits, int64_t k) {
  const int64_t rows = logits.size(0), n = logits.size(1);
  const torch::Tensor values = torch::empty({rows, k}, logits.options());
  const torch::Tensor indices = torch::empty({rows, k}, logits.options().dtype(torch::kInt64));
  LargestK largest(n);
  for (int64_t r = 0; r < rows; ++r) {
    const float* row = logits.data_ptr<float>() + r * n;
    const int64_t* kept = largest.select(row, k);
    float* out_values = values.data_ptr<float>() + r * k;
    int64_t* out_indices = indices.data_ptr<int64_t>() + r * k;
    for (int64_t j = 0; j < k; ++j) {
      out_indices[j] = kept[j];
      out_values[j] = row[kept[j]];
    }
  }
  return {values, indices};
}

int64_t kept_count(const SamplingOptions& options, int64_t codes) {
  return options.top_k_fraction > 0
             ? std::max<int64_t>(1, static_cast<int64_t>(std::ceil(options.top_k_fraction * codes)))
             : codes;
}

// log(-log(u)), u ~ U(0, 1) clamped to [1e-20, 1]: minus the Gumbel noise of `sizes`
// draws, in the order and with the operators sample_codes draws them.
torch::Tensor log_minus_log_uniform(at::IntArrayRef sizes) {
  return torch::rand(sizes).clamp_(1e-20, 1.0).log_().neg_().log_();
}

#if defined(__x86_64__)
// The largest of n floats and Σ e^(x - largest): a softmax's statistics.
MS_AVX512_BF16 std::pair<float, float> softmax_statistics(const float* x, int64_t n) {
  __m512 largest = _mm512_set1_ps(-INFINITY);
  for (int64_t i = 0; i < n; i += 16) {
    const __mmask16 lanes = avx512::first_lanes(n - i);
    largest = _mm512_mask_max_ps(largest, lanes, largest, _mm512_maskz_loadu_ps(lanes, x + i));
  }
  const float top = _mm512_reduce_max_ps(largest);
  __m512 sum = _mm512_setzero_ps();
  for (int64_t i = 0; i < n; i += 16) {
    const __mmask16 lanes = avx512::first_lanes(n - i);
    const __m512 e = avx512::exp_ps(_mm512_sub_ps(_mm512_maskz_loadu_ps(lanes, x + i), _mm512_set1_ps(top)));
    sum = _mm512_mask_add_ps(sum, lanes, sum, e);
  }
  return {top, _mm512_reduce_add_ps(sum)};
}

// draw_guided_codes on raw CPU rows: guidance, top-k, the Gumbel-max draw and the drawn
// code's probability fused per position, and only at the positions that keep their
// draw. The same arithmetic as the tensor path, whose noise it draws alike.
template <typename Logit>
GuidedDraw draw_on_rows(const torch::Tensor& both, double scale, const SamplingOptions& options, const torch::Tensor& needed,
                        const torch::Tensor& current, bool with_confidence) {
  const int64_t b = needed.size(0), length = needed.size(1), codes = both.size(2), k = kept_count(options, codes);
  const torch::Tensor lnl = log_minus_log_uniform({b, length, k});
  const torch::Tensor drawn = torch::empty({b, length}, torch::kInt64).copy_(current);
  const torch::Tensor confidence = with_confidence ? torch::zeros({b, length}) : torch::Tensor();
  const torch::Tensor need = needed.to(torch::kBool).contiguous();
  const bool* needs = need.data_ptr<bool>();
  const float* noise_rows = lnl.data_ptr<float>();
  int64_t* codes_out = drawn.data_ptr<int64_t>();
  float* confidence_out = with_confidence ? confidence.data_ptr<float>() : nullptr;
  const auto* logits = reinterpret_cast<const Logit*>(both.data_ptr());
  const float guidance = static_cast<float>(scale), temperature = static_cast<float>(std::max(options.temperature, 1e-10));
  std::vector<float> row(static_cast<size_t>(codes));
  std::vector<int64_t> all(static_cast<size_t>(codes));
  for (int64_t i = 0; i < codes; ++i) all[i] = i;
  LargestK largest(codes);
  for (int64_t position = 0; position < b * length; ++position) {
    if (!needs[position]) continue;
    const Logit* c = logits + position * codes;
    const Logit* u = logits + (b * length + position) * codes;  // the unconditional half
    if (scale == 1.0) {
      for (int64_t i = 0; i < codes; ++i) row[i] = static_cast<float>(c[i]);
    } else {
      for (int64_t i = 0; i < codes; ++i) {
        const float ci = static_cast<float>(c[i]), ui = static_cast<float>(u[i]);
        row[i] = ui + guidance * (ci - ui);
      }
    }
    const int64_t* kept = k < codes ? largest.select(row.data(), k) : all.data();
    const float* noise = noise_rows + position * k;
    int64_t best = 0;  // the first largest, as argmax
    float best_value = row[kept[0]] / temperature - noise[0];
    for (int64_t j = 1; j < k; ++j) {
      const float value = row[kept[j]] / temperature - noise[j];
      if (value > best_value) best = j, best_value = value;
    }
    const int64_t code = kept[best];
    codes_out[position] = code;
    if (confidence_out) {
      const auto [top, sum] = softmax_statistics(row.data(), codes);
      confidence_out[position] = std::exp(row[code] - top) / sum;
    }
  }
  return {drawn, confidence};
}
#endif

TextFeatures repeat_twice(const TextFeatures& f) {
  return {torch::cat({f.pooled, f.pooled}), torch::cat({f.tokens, f.tokens}),
          torch::cat({f.padding_mask, f.padding_mask})};
}

}  // namespace

torch::Tensor lowest_scored(const torch::Tensor& scores, const torch::Tensor& count, const torch::Tensor& target) {
  if (!scores.is_cpu() || scores.scalar_type() != torch::kFloat || !scores.is_contiguous() || !kernels_enabled())
    return ranks(scores).lt(count) & target;
  const int64_t b = scores.size(0), length = scores.size(1);
  const torch::Tensor counts = count.to(torch::kInt64).expand({b, 1}).contiguous(),
                      targets = target.to(torch::kBool).expand({b, length}).contiguous();
  torch::Tensor chosen = torch::zeros({b, length}, torch::kBool);
  const float* all_scores = scores.data_ptr<float>();
  const int64_t* count_of = counts.data_ptr<int64_t>();
  const bool* is_target = targets.data_ptr<bool>();
  bool* is_chosen = chosen.data_ptr<bool>();
  std::vector<int64_t> order(static_cast<size_t>(length));
  for (int64_t r = 0; r < b; ++r) {
    const float* row = all_scores + r * length;
    const int64_t n = std::clamp<int64_t>(count_of[r], 0, length);
    for (int64_t i = 0; i < length; ++i) order[i] = i;
    std::nth_element(order.begin(), order.begin() + n, order.end(),
                     [&](int64_t i, int64_t j) { return row[i] < row[j] || (row[i] == row[j] && i < j); });
    for (int64_t i = 0; i < n; ++i) is_chosen[r * length + order[i]] = is_target[r * length + order[i]];
  }
  return chosen;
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
  if (k < codes && logits.is_cpu() && logits.scalar_type() == torch::kFloat && kernels_enabled()) {
    std::vector<int64_t> sizes = logits.sizes().vec();
    sizes.back() = k;
    std::tie(kept, index) = top_k_rows(logits.reshape({-1, codes}).contiguous(), k);
    kept = kept.view(sizes);
    index = index.view(sizes);
  } else if (k < codes) {
    std::tie(kept, index) = logits.topk(k, -1, /*largest=*/true, /*sorted=*/false);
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
#if defined(__x86_64__)
  if (both.is_cpu() && options.gumbel && both.is_contiguous() && FewRowMatmul::supported()) {
    if (both.scalar_type() == torch::kFloat)
      return draw_on_rows<float>(both, scale, options, needed, current, with_confidence);
    if (both.scalar_type() == torch::kBFloat16)
      return draw_on_rows<c10::BFloat16>(both, scale, options, needed, current, with_confidence);
  }
#endif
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
  run_few_row_work(text.tokens, 2 * b * text.tokens.size(1),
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
  run_few_row_work(layout.added, 2 * b * length, [&] {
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
  run_few_row_work(layout.added, 2 * b * codes.size(2), [&] {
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
