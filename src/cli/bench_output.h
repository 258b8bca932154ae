// What the `bench` commands end with: their result as JSON, on stdout and in the file
// `--json` names.
#pragma once
#include <cxxopts.hpp>
#include <nlohmann/json.hpp>

namespace ms::cli {

// Writes `result` to the file `--json` names, when it names one (atomically).
void save_json_if_asked(const nlohmann::json& result, const cxxopts::ParseResult& args);

// `result` with bench::build_facts() under "build".
nlohmann::json with_build_facts(nlohmann::json result);

// Prints with_build_facts(result) (indented), and saves it as save_json_if_asked does.
void print_and_save_json(const nlohmann::json& result, const cxxopts::ParseResult& args);

}  // namespace ms::cli
