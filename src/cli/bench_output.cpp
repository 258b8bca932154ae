#include "src/cli/bench_output.h"

#include <iostream>

#include "src/bench/measures.h"
#include "src/util/files.h"

namespace ms::cli {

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
