// What every benchmark reports beside its timings: medians and quantiles, the peak
// resident memory, the thread variables the process started with, and what the binary was
// built with.
#pragma once
#include <nlohmann/json.hpp>

#include <string>
#include <vector>

namespace ms::bench {

// The instructions the streaming benchmarks send, in turn.
const std::vector<std::string>& benchmark_prompts();

// The q-quantile (0 <= q <= 1) of non-empty `values`, interpolated between neighbours.
double percentile(std::vector<double> values, double q);

// Peak resident memory of this process so far, in MB.
double peak_resident_mb();

// The libgomp variables this process started with (the CLI's process policy sets them):
// each name with its value, or null where unset.
nlohmann::json thread_environment();

// What the binary was built with and runs: LibTorch's version, the config's `kernels`,
// whether the oneDNN and few-row CPU kernels are compiled in and run (usable on this CPU
// and allowed by `kernels`), NCCL, CUDA devices seen.
nlohmann::json build_facts();

}  // namespace ms::bench
