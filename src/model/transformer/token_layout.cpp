#include "src/model/transformer/token_layout.h"

namespace ms::model {

int64_t padded_to_compression(int64_t tokens, int64_t compression) {
  return (tokens + compression - 1) / compression * compression;
}

TokenLayout TokenLayout::of(const torch::Tensor& memory_lengths, const torch::Tensor& target_lengths,
                            int64_t compression) {
  TORCH_CHECK(memory_lengths.dim() == 1 && memory_lengths.sizes() == target_lengths.sizes() && compression >= 1,
              "TokenLayout: memory and target lengths (B) and a compression of at least 1, got ",
              memory_lengths.sizes(), ", ", target_lengths.sizes(), " and ", compression);
  const torch::Tensor ends = memory_lengths + target_lengths;
  const int64_t length = padded_to_compression(ends.numel() > 0 ? ends.max().item<int64_t>() : 0, compression);
  const torch::Tensor positions = torch::arange(length, memory_lengths.options()).unsqueeze(0);
  TokenLayout layout;
  layout.memory_lengths = memory_lengths;
  layout.target = positions.ge(memory_lengths.unsqueeze(1)) & positions.lt(ends.unsqueeze(1));
  layout.padding = positions.ge(ends.unsqueeze(1));
  return layout;
}

}  // namespace ms::model
