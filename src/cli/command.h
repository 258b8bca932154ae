// Git-style subcommands. Each command file registers itself with a static
// `CommandRegistration`; main() only dispatches. A command receives the arguments
// after its name and returns the process exit code; errors are thrown as UsageError
// (exit 2) or DataError (exit 1) and printed once by main().
#pragma once
#include <cxxopts.hpp>
#include <functional>
#include <string>
#include <vector>

namespace ms::cli {

struct Command {
  std::string name;     // words separated by spaces, e.g. "data check"
  std::string summary;  // one line for `motionstream help`
  std::function<int(int argc, char** argv)> run;
};

std::vector<Command>& commands();

struct CommandRegistration {
  CommandRegistration(std::string name, std::string summary, std::function<int(int, char**)> run) {
    commands().push_back({std::move(name), std::move(summary), std::move(run)});
  }
};

// Parses `argc/argv` with `options`; `--help` prints usage and exits 0; unknown
// options, a missing value or a wrong type are UsageErrors naming the option.
cxxopts::ParseResult parse_or_throw(cxxopts::Options& options, int argc, char** argv);

// Value of a required option, or a UsageError naming it.
std::string required(const cxxopts::ParseResult& args, const std::string& name);

}  // namespace ms::cli
