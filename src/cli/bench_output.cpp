#include "src/cli/bench_output.h"

#include <sys/resource.h>

#include <algorithm>
#include <cstdlib>
#include <iostream>

#include <torch/version.h>

#include "src/model/few_row_matmul.h"
#include "src/model/onednn_kernels.h"
#include "src/util/files.h"
#include "train/distributed.h"

namespace ms::cli {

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

void save_json_if_asked(const nlohmann::json& result, const cxxopts::ParseResult& args) {
  if (!args.count("json")) return;
  const std::string text = result.dump(2) + "\n";
  write_file_atomic(args["json"].as<std::string>(), [&](std::ostream& out) { out << text; });
}

nlohmann::json build_facts() {
  return {{"libtorch", TORCH_VERSION},
          {"onednn_kernels", model::PackedMatmul::available()},
          {"few_row_kernels", model::FewRowMatmul::supported()},
          {"nccl", train::nccl_built()},
          {"cuda_devices", torch::cuda::device_count()}};
}

void print_and_save_json(const nlohmann::json& result, const cxxopts::ParseResult& args) {
  nlohmann::json with_build = result;
  with_build["build"] = build_facts();
  std::cout << with_build.dump(2) << "\n";
  save_json_if_asked(with_build, args);
}

}  // namespace ms::cli
