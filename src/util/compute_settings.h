// Process-wide compute settings taken from the config: device, CPU threads, seeds.
#pragma once
#include <c10/core/Device.h>

#include <cstdint>
#include <string>

namespace ms {

// "auto" -> cuda when available, else cpu; "cpu"; "cuda" / "cuda:N". Asking for CUDA
// on a machine without it is a UsageError naming the value.
c10::Device resolve_device(const std::string& spec);

// Intra-op threads for LibTorch and OpenBLAS. (libgomp reads OMP_WAIT_POLICY only at
// load time: the scripts export OMP_WAIT_POLICY=PASSIVE before starting the binary.)
void configure_threads(int64_t threads);
// The same with OpenBLAS's pool sized apart (docs/performance.md, "Threads").
void configure_threads(int64_t threads, int64_t blas_threads);

// Seeds LibTorch's CPU and CUDA generators.
void seed_everything(int64_t seed);

}  // namespace ms
