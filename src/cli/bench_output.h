// What the `bench` commands share: --kernels-off, and the result as JSON, on stdout and
// in the file `--json` names.
#pragma once
#include <cxxopts.hpp>
#include <nlohmann/json.hpp>
#include <string>

#include "src/kernels/kernel_options.h"

namespace ms::cli {

// --kernels-off HOOK,...: hooks of the kernel backend a benchmark leaves to the reference
// path, to measure what each pays.
void add_kernels_off_option(cxxopts::Options& options);
// Installs `choice` with the hooks --kernels-off names declined (after configure_process);
// returns the list as given ("" for none). An unknown hook is a UsageError naming them all.
std::string apply_kernels_off(kernels::Kernels choice, const cxxopts::ParseResult& args);

// Writes `result` to the file `--json` names, when it names one (atomically).
void save_json_if_asked(const nlohmann::json& result, const cxxopts::ParseResult& args);

// `result` with bench::build_facts() under "build".
nlohmann::json with_build_facts(nlohmann::json result);

// Prints with_build_facts(result) (indented), and saves it as save_json_if_asked does.
void print_and_save_json(const nlohmann::json& result, const cxxopts::ParseResult& args);

}  // namespace ms::cli
