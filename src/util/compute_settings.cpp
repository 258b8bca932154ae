#include "src/util/compute_settings.h"

#include <dlfcn.h>
#include <torch/torch.h>

#include "src/util/error.h"

namespace ms {

c10::Device resolve_device(const std::string& spec) {
  if (spec == "auto") return torch::cuda::is_available() ? c10::Device(c10::kCUDA, 0) : c10::Device(c10::kCPU);
  if (spec == "cpu") return c10::Device(c10::kCPU);
  c10::Device device(c10::kCPU);
  try {
    device = c10::Device(spec);
  } catch (const c10::Error&) {
    throw UsageError("device '" + spec + "' is not auto, cpu, cuda or cuda:N");
  }
  if (device.is_cuda()) {
    const int64_t count = torch::cuda::is_available() ? static_cast<int64_t>(torch::cuda::device_count()) : 0;
    if (count == 0) throw UsageError("device '" + spec + "': this LibTorch build or machine has no CUDA device");
    if (device.has_index() && device.index() >= count)
      throw UsageError("device '" + spec + "': only " + std::to_string(count) + " CUDA device(s)");
  }
  return device;
}

void configure_threads(int64_t threads) { configure_threads(threads, threads); }

void configure_threads(int64_t threads, int64_t blas_threads) {
  // OpenBLAS's pthread build runs blas_threads of its own. Its OpenMP build runs on
  // OpenMP's threads, as many as OpenMP's count, which this call sets too: so LibTorch's
  // comes after, and there blas_threads has no effect.
  using SetThreads = void (*)(int);
  if (auto set = reinterpret_cast<SetThreads>(dlsym(RTLD_DEFAULT, "openblas_set_num_threads")))
    set(static_cast<int>(blas_threads));
  torch::set_num_threads(static_cast<int>(threads));
}

void seed_everything(int64_t seed) { torch::manual_seed(static_cast<uint64_t>(seed)); }

}  // namespace ms
