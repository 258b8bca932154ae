// The options every config-driven command shares: --config, --set (repeatable), and
// --run-dir (a shortcut for --set run_dir=...).
#pragma once
#include "src/cli/command.h"
#include "src/config/config.h"

namespace ms::cli {

void add_config_options(cxxopts::Options& options);
config::Resolved load_config(const cxxopts::ParseResult& args);

}  // namespace ms::cli
