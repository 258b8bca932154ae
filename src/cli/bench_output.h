// What the `bench` commands end with: their result as JSON, on stdout and in the file
// `--json` names, and the peak resident memory and thread environment they report.
#pragma once
#include <cxxopts.hpp>
#include <nlohmann/json.hpp>

#include <vector>

namespace ms::cli {

// The q-quantile (0 <= q <= 1) of non-empty `values`, interpolated between neighbours.
double percentile(std::vector<double> values, double q);

// Peak resident memory of this process so far, in MB.
double peak_resident_mb();

// The libgomp variables this process started with (process_policy.h sets them): each
// name with its value, or null where unset.
nlohmann::json thread_environment();

// Writes `result` to the file `--json` names, when it names one (atomically).
void save_json_if_asked(const nlohmann::json& result, const cxxopts::ParseResult& args);

// What the binary was built with: LibTorch's version, whether the oneDNN and few-row CPU
// kernels are compiled in and usable on this CPU, NCCL, CUDA devices seen.
nlohmann::json build_facts();

// Prints `result` (indented) with build_facts() under "build", and saves that as
// save_json_if_asked does.
void print_and_save_json(const nlohmann::json& result, const cxxopts::ParseResult& args);

}  // namespace ms::cli
