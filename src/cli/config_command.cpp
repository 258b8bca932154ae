// motionstream config: print the resolved config, one value, or every key.
#include <iostream>

#include "src/cli/command_context.h"
#include "src/config/loader.h"

namespace ms::cli {
namespace {

int run_config(int argc, char** argv) {
  cxxopts::Options options(argv[0], "Print the fully resolved config (defaults < file < --set).");
  add_config_options(options);
  options.add_options()("keys", "List every key with its type, default and help")
      ("get", "Print the value of one key (for scripts)", cxxopts::value<std::string>());
  auto args = parse_or_throw(options, argc, argv);
  if (args.count("keys")) {
    std::cout << train::describe_config_keys();
    return 0;
  }
  const train::ResolvedConfig resolved = load_config(args);
  if (args.count("get")) std::cout << config::get_value(resolved.yaml, args["get"].as<std::string>()) << "\n";
  else std::cout << resolved.yaml;
  return 0;
}

const CommandRegistration registration("config", "Print the resolved config (--keys: every option)", run_config);

}  // namespace
}  // namespace ms::cli
