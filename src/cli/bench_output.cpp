#include "src/cli/bench_output.h"

#include <algorithm>
#include <iostream>
#include <vector>

#include "src/bench/measures.h"
#include "src/kernels/kernel_choice.h"
#include "src/util/choice_names.h"
#include "src/util/error.h"
#include "src/util/files.h"

namespace ms::cli {
namespace {

// "a, b, c": the kernel hooks' names.
std::string hook_names() {
  std::string all;
  for (const std::string& name : choice_names(kernels::kKernelHooks)) all += (all.empty() ? "" : ", ") + name;
  return all;
}

// "a,b" -> the hooks of those names (kernels::kKernelHooks); a UsageError for another name.
std::vector<kernels::KernelHook> hooks_named(const std::string& list) {
  std::vector<kernels::KernelHook> hooks;
  for (size_t begin = 0; begin < list.size();) {
    const size_t end = std::min(list.find(',', begin), list.size());
    const std::string name = list.substr(begin, end - begin);
    const kernels::KernelHook* hook = choice_value(kernels::kKernelHooks, name);
    if (!hook) throw UsageError("--kernels-off: no kernel hook '" + name + "' (the hooks: " + hook_names() + ")");
    hooks.push_back(*hook);
    begin = end + 1;
  }
  return hooks;
}

}  // namespace

void add_kernels_off_option(cxxopts::Options& options) {
  options.add_options()("kernels-off",
                        "Kernel backend hooks left to the reference path, comma-separated (" + hook_names() +
                            "): what each pays",
                        cxxopts::value<std::string>()->default_value(""));
}

std::string apply_kernels_off(kernels::Kernels choice, const cxxopts::ParseResult& args) {
  const std::string off = args["kernels-off"].as<std::string>();
  if (!off.empty()) kernels::use_kernels(choice, hooks_named(off));
  return off;
}

void save_json_if_asked(const nlohmann::json& result, const cxxopts::ParseResult& args) {
  if (!args.count("json")) return;
  const std::string text = result.dump(2) + "\n";
  write_file_atomic(args["json"].as<std::string>(), [&](std::ostream& out) { out << text; });
}

nlohmann::json with_build_facts(nlohmann::json result) {
  result["build"] = bench::build_facts();
  return result;
}

void print_and_save_json(const nlohmann::json& result, const cxxopts::ParseResult& args) {
  const nlohmann::json with_build = with_build_facts(result);
  std::cout << with_build.dump(2) << "\n";
  save_json_if_asked(with_build, args);
}

}  // namespace ms::cli
