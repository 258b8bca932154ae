#include "src/cli/command.h"

#include <cstdlib>
#include <iostream>

#include "src/util/error.h"

namespace ms::cli {

std::vector<Command>& commands() {
  static std::vector<Command> registry;
  return registry;
}

cxxopts::ParseResult parse_or_throw(cxxopts::Options& options, int argc, char** argv) {
  options.add_options()("h,help", "Show this help");
  try {
    auto result = options.parse(argc, argv);
    if (result.count("help")) {
      std::cout << options.help() << std::endl;
      std::exit(0);
    }
    if (!result.unmatched().empty())
      throw UsageError("unexpected argument '" + result.unmatched().front() + "' (see --help)");
    return result;
  } catch (const cxxopts::exceptions::exception& e) {
    throw UsageError(std::string(e.what()) + " (see --help)");
  }
}

std::string required(const cxxopts::ParseResult& args, const std::string& name) {
  if (!args.count(name)) throw UsageError("missing required option --" + name + " (see --help)");
  return args[name].as<std::string>();
}

}  // namespace ms::cli
