#include "src/config/loader.h"

#include <set>
#include <sstream>

#include "src/util/error.h"
#include "src/util/files.h"

namespace ms::config {
namespace fs = std::filesystem;
namespace {

YAML::Node parse_yaml(const std::string& text, const std::string& source) {
  try {
    return YAML::Load(text);
  } catch (const YAML::ParserException& e) {
    throw UsageError(source + ":" + std::to_string(e.mark.line + 1) + ": invalid YAML: " + e.msg);
  }
}

// Applies `file` after its base chain. `seen` guards against base cycles.
void apply_file(Schema& schema, const fs::path& file, std::set<fs::path>& seen) {
  if (!fs::exists(file)) throw UsageError(file.string() + ": config file not found");
  const fs::path canonical = fs::canonical(file);
  if (!seen.insert(canonical).second) throw UsageError(file.string() + ": base files form a cycle");
  YAML::Node root = parse_yaml(read_file(file), file.string());
  if (root.IsMap() && root["base"]) {
    const YAML::Node base = root["base"];
    if (!base.IsScalar()) throw UsageError(where(file.string(), base) + ": 'base' expects a file name");
    const fs::path base_path = file.parent_path() / base.Scalar();
    if (!fs::exists(base_path))
      throw UsageError(where(file.string(), base) + ": base file '" + base_path.string() + "' not found");
    apply_file(schema, base_path, seen);
    root.remove("base");
  }
  schema.apply_yaml(root, file.string());
}

}  // namespace

std::string read_config(Schema& schema, const fs::path& file, const std::vector<std::string>& overrides,
                        bool check_paths) {
  std::string source;
  if (file.empty()) {
    source = "configs/tiny.yaml (embedded)";
    schema.apply_yaml(parse_yaml(embedded_tiny_yaml(), source), source);
  } else {
    source = file.string();
    std::set<fs::path> seen;
    apply_file(schema, file, seen);
  }
  for (const auto& assignment : overrides) schema.apply_override(assignment);
  if (check_paths) schema.validate_final();
  return source;
}

std::string get_value(const std::string& resolved_yaml, const std::string& key) {
  YAML::Node node = YAML::Load(resolved_yaml);
  std::stringstream path(key);
  for (std::string part; std::getline(path, part, '.');) {
    if (!node.IsMap() || !node[part]) throw UsageError("unknown key '" + key + "' (motionstream config --keys)");
    node.reset(node[part]);
  }
  YAML::Emitter out;
  out << node;
  return out.c_str();
}

void write_resolved(const std::string& resolved_yaml, const fs::path& run_dir) {
  write_file_atomic(run_dir / "config.yaml", [&](std::ostream& out) { out << resolved_yaml; });
}

}  // namespace ms::config
