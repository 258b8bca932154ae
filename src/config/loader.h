// Reading a config, Marian-style: the options every component declares
// (src/util/option_declarations.h) are read into their fields from, later wins, their
// initial values < a config file (which may name a `base:` file, resolved relative to
// itself) < `--set section.key=value` overrides. Without a file the embedded
// configs/tiny.yaml is read. This layer knows no component: the run's config
// (train/run_config.h) declares what it holds into a Schema and asks for it to be read.
#pragma once
#include <filesystem>
#include <string>
#include <vector>

#include "src/config/schema.h"

namespace ms::config {

// Reads `file` (empty: the embedded tiny config) with its base chain into `schema`'s
// fields, then `overrides` ("key=value"), and checks what needs every layer (existing
// paths; not with `check_paths` false, for a config read before the runs that make its
// files). Returns the name of the source ("configs/tiny.yaml (embedded)" without a file).
// Throws UsageError naming file:line and key on any problem.
std::string read_config(Schema& schema, const std::filesystem::path& file, const std::vector<std::string>& overrides,
                        bool check_paths = true);

// The value of one key of a resolved config's YAML, as YAML text (for scripts).
std::string get_value(const std::string& resolved_yaml, const std::string& key);

// Writes RUN_DIR/config.yaml (atomically), as every run does.
void write_resolved(const std::string& resolved_yaml, const std::filesystem::path& run_dir);

// The embedded configs/tiny.yaml text (generated at build time).
const char* embedded_tiny_yaml();

}  // namespace ms::config
