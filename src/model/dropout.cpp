#include "src/model/dropout.h"

#include <ATen/Dispatch.h>
#include <ATen/Parallel.h>

#include <cmath>
#include <limits>

namespace ms::model {

namespace {

// SplitMix64's `call`-th output (from 1) of the stream seeded with `seed`: a counter-based
// generator, so threads can draw their parts of one stream independently.
uint64_t splitmix64(uint64_t seed, uint64_t call) {
  uint64_t z = seed + call * 0x9E3779B97F4A7C15ull;
  z = (z ^ (z >> 30)) * 0xBF58476D1CE4E5B9ull;
  z = (z ^ (z >> 27)) * 0x94D049BB133111EBull;
  return z ^ (z >> 31);
}

}  // namespace

torch::Tensor fast_dropout(const torch::Tensor& x, double p, bool training) {
  TORCH_CHECK(p >= 0 && p <= 1, "dropout probability must be in [0, 1], got ", p);
  if (!training || p == 0) return x;
  if (p == 1) return x * 0;
  // CUDA's own kernel already draws its mask in parallel (Philox): only the CPU's is slow.
  if (!x.device().is_cpu()) return torch::dropout(x, p, training);
  // One draw from LibTorch's default generator seeds the stream (reproducible from the seed).
  const uint64_t seed = static_cast<uint64_t>(
      torch::randint(std::numeric_limits<int64_t>::max(), {1}, torch::TensorOptions().dtype(torch::kInt64))
          .item<int64_t>());
  const uint32_t drop_below = static_cast<uint32_t>(std::lround(p * 65536.0));
  torch::Tensor noise = torch::empty(x.sizes(), x.options().requires_grad(false));
  const int64_t n = noise.numel(), groups = (n + 3) / 4;  // four elements a draw
  AT_DISPATCH_FLOATING_TYPES_AND2(at::kBFloat16, at::kHalf, noise.scalar_type(), "ms_dropout", [&] {
    scalar_t* out = noise.data_ptr<scalar_t>();
    const scalar_t scale = static_cast<scalar_t>(1.0 / (1.0 - p)), zero = static_cast<scalar_t>(0);
    at::parallel_for(0, groups, 1 << 12, [&](int64_t begin, int64_t end) {
      for (int64_t group = begin; group < end; ++group) {
        const uint64_t bits = splitmix64(seed, static_cast<uint64_t>(group) + 1);
        for (int64_t k = 0, i = 4 * group; k < 4 && i + k < n; ++k)
          out[i + k] = ((bits >> (16 * k)) & 0xFFFF) < drop_below ? zero : scale;
      }
    });
  });
  return x * noise;
}

}  // namespace ms::model
