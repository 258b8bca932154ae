#include "src/bench/measures.h"

#include <sys/resource.h>
#include <torch/version.h>

#include <algorithm>
#include <cstdlib>

#include "src/kernels/kernel_choice.h"
#include "src/util/build_commit.h"
#include "src/util/choice_names.h"
#include "train/distributed.h"

namespace ms::bench {

const std::vector<std::string>& benchmark_prompts() {
  static const std::vector<std::string> prompts = {
      "a person walks forward", "then turns around and walks back", "a person waves with the right hand",
      "jumps up and down twice", "a man kicks with his left leg", "squats down and stands up",
      "a person runs in a circle", "raises both arms over the head", "sits down on a chair",
      "side steps to the left"};
  return prompts;
}

double percentile(std::vector<double> values, double q) {
  std::sort(values.begin(), values.end());
  const double at = q * static_cast<double>(values.size() - 1);
  const size_t lo = static_cast<size_t>(at), hi = std::min(lo + 1, values.size() - 1);
  return values[lo] + (at - static_cast<double>(lo)) * (values[hi] - values[lo]);
}

double peak_resident_mb() {
  rusage usage{};
  ::getrusage(RUSAGE_SELF, &usage);
  return static_cast<double>(usage.ru_maxrss) / 1024.0;  // kilobytes on Linux
}

nlohmann::json thread_environment() {
  nlohmann::json variables;
  for (const char* name : {"OMP_WAIT_POLICY", "GOMP_SPINCOUNT"}) {
    const char* value = std::getenv(name);
    variables[name] = value ? nlohmann::json(value) : nlohmann::json(nullptr);
  }
  return variables;
}

nlohmann::json build_facts() {
  const kernels::KernelSupport support = kernels::kernel_support();
  return {{"commit", build_commit()},
          {"libtorch", TORCH_VERSION},
          {"kernels", *choice_name(kernels::kKernelChoices, kernels::kernels_in_use())},
          {"kernels_built", support.built},
          {"onednn_kernels", support.onednn_products},
          {"few_row_kernels", support.few_row_kernels},
          {"nccl", train::nccl_built()},
          {"cuda_devices", torch::cuda::device_count()}};
}

}  // namespace ms::bench
