#include "src/kernels/decoding_kernels.h"

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <cstring>
#include <functional>
#include <vector>

#include "src/kernels/few_row_matmul.h"
#include "src/model/transformer/decoding.h"

#if defined(__x86_64__)
#include "src/kernels/avx512_math.h"
#endif

namespace ms::kernels {

namespace {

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
std::pair<torch::Tensor, torch::Tensor> draw_on_rows(const torch::Tensor& both, double scale, double temperature_in,
                                                     int64_t k, const torch::Tensor& needed, const torch::Tensor& current,
                                                     bool with_confidence) {
  const int64_t b = needed.size(0), length = needed.size(1), codes = both.size(2);
  const torch::Tensor lnl = model::log_minus_log_uniform({b, length, k});
  const torch::Tensor drawn = torch::empty({b, length}, torch::kInt64).copy_(current);
  const torch::Tensor confidence = with_confidence ? torch::zeros({b, length}) : torch::Tensor();
  const torch::Tensor need = needed.to(torch::kBool).contiguous();
  const bool* needs = need.data_ptr<bool>();
  const float* noise_rows = lnl.data_ptr<float>();
  int64_t* codes_out = drawn.data_ptr<int64_t>();
  float* confidence_out = with_confidence ? confidence.data_ptr<float>() : nullptr;
  const auto* logits = reinterpret_cast<const Logit*>(both.data_ptr());
  const float guidance = static_cast<float>(scale), temperature = static_cast<float>(std::max(temperature_in, 1e-10));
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
  return std::make_pair(drawn, confidence);
}
#endif


}  // namespace

std::optional<std::pair<torch::Tensor, torch::Tensor>> top_k_rows(const torch::Tensor& logits_in, int64_t k) {
  if (!logits_in.is_cpu() || logits_in.scalar_type() != torch::kFloat || logits_in.dim() != 2) return std::nullopt;
  const torch::Tensor logits = logits_in.contiguous();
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
  return std::make_pair(values, indices);
}

torch::Tensor lowest_scored_on_rows(const torch::Tensor& scores, const torch::Tensor& count, const torch::Tensor& target) {
  if (!scores.is_cpu() || scores.scalar_type() != torch::kFloat || !scores.is_contiguous()) return {};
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

std::optional<std::pair<torch::Tensor, torch::Tensor>> draw_guided_on_rows(const torch::Tensor& both, double scale,
                                                                           double temperature, int64_t k,
                                                                           const torch::Tensor& needed,
                                                                           const torch::Tensor& current,
                                                                           bool with_confidence) {
#if defined(__x86_64__)
  if (both.is_cpu() && both.is_contiguous() && FewRowMatmul::supported()) {
    if (both.scalar_type() == torch::kFloat)
      return draw_on_rows<float>(both, scale, temperature, k, needed, current, with_confidence);
    if (both.scalar_type() == torch::kBFloat16)
      return draw_on_rows<c10::BFloat16>(both, scale, temperature, k, needed, current, with_confidence);
  }
#endif
  return std::nullopt;
}

}  // namespace ms::kernels
