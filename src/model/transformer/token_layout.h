// The token rows of one transformer pass: [memory | target | padding]. Memory tokens are
// the previous segment's, given (paper §3.2, "Memory Tokens"); target tokens are the ones
// predicted; the padding fills every row to one length, a multiple of the compression R,
// since token compression merges R neighbours into one position (§3.2). Training batches,
// decoding, the pipeline and the compute bound all lay tokens out this way.
#pragma once
#include <torch/torch.h>

#include <cstdint>

namespace ms::model {

// `tokens` rounded up to a multiple of `compression`.
int64_t padded_to_compression(int64_t tokens, int64_t compression);

struct TokenLayout {
  torch::Tensor memory_lengths;  // (B) int64
  torch::Tensor target;          // (B, L) bool: the positions predicted
  torch::Tensor padding;         // (B, L) bool: the positions after each row's target

  // Row i holds memory_lengths[i] memory tokens, then target_lengths[i] target tokens;
  // L is the shortest multiple of `compression` that holds the longest row.
  static TokenLayout of(const torch::Tensor& memory_lengths, const torch::Tensor& target_lengths, int64_t compression);
  int64_t length() const { return target.size(1); }
  TokenLayout to(const c10::Device& device) const { return {memory_lengths.to(device), target.to(device), padding.to(device)}; }
};

}  // namespace ms::model
