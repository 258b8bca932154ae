// Dropout's mask drawn fast on the CPU, for the kernel backend (kernels/cpu_backend.h).
// LibTorch 1.13's CPU dropout draws its Bernoulli mask one element at a time from the
// locked Mersenne Twister (CPUGeneratorImpl::random64), a large share of a paper-size
// training step at the paper's dropout of 0.2. Here one 64-bit draw from LibTorch's
// generator seeds a SplitMix64 stream that gives four 16-bit uniforms per call, eight calls
// at a time with AVX-512, so runs stay reproducible from the seed (the trainer's per-step
// seeding covers it) and the mask costs little. SplitMix64 is counter-based: the threads
// draw their parts of the one stream, and the mask does not depend on their number.
// Keep probability is quantised to 1/65536. CUDA's own dropout kernel is parallel already:
// the backend leaves it to LibTorch.
#pragma once
#include <torch/torch.h>

namespace ms::kernels {

// `x` (on the CPU) with each element zeroed with probability `p` in (0, 1) and the rest
// scaled by 1/(1-p).
torch::Tensor fast_dropout(const torch::Tensor& x, double p);

}  // namespace ms::kernels
