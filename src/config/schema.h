// A registry of typed configuration options, Marian-style: each option is declared
// once (key, field, default, help, constraint) and the schema then parses YAML and
// --set overrides into the bound fields, strictly. Unknown keys, wrong types and out
// of range values are UsageErrors naming the source (file:line or --set), the key
// path, what was expected and, for a typo, the closest valid key.
#pragma once
#include <yaml-cpp/yaml.h>

#include <cstdint>
#include <functional>
#include <map>
#include <memory>
#include <optional>
#include <stdexcept>
#include <string>
#include <utility>
#include <vector>

#include "src/util/option_declarations.h"

namespace ms::config {

using ms::Constraint;

// Receives every component's declarations (src/util/option_declarations.h).
class Schema : public OptionSink {
 public:
  // Declares `key` (dotted path) bound to `field`; the field's current value is the
  // default (the initial value its Options struct gives it).
  template <typename T>
  void add(const std::string& key, T* field, const std::string& help, Constraint<T> constraint = {});
  // The declarations, read into this schema: OptionDeclarations(schema).
  void declare(const std::string& key, bool* field, const std::string& help, const Constraint<bool>& c) override;
  void declare(const std::string& key, int* field, const std::string& help, const Constraint<int>& c) override;
  void declare(const std::string& key, int64_t* field, const std::string& help, const Constraint<int64_t>& c) override;
  void declare(const std::string& key, double* field, const std::string& help, const Constraint<double>& c) override;
  void declare(const std::string& key, std::string* field, const std::string& help,
               const Constraint<std::string>& c) override;
  void declare(const std::string& key, std::vector<int64_t>* field, const std::string& help,
               const Constraint<std::vector<int64_t>>& c) override;
  void declare_choice(const std::string& key, const std::string& help, const std::vector<std::string>& names,
                      std::function<std::string()> get, std::function<bool(const std::string&)> set) override;

  // Applies every key of a YAML map (nested maps are sections); `source` is the file
  // name used in messages. A top-level `base:` is not handled here (see loader).
  void apply_yaml(const YAML::Node& root, const std::string& source);
  // Applies one `key=value` override (value parsed as YAML).
  void apply_override(const std::string& assignment);
  // Checks that run once every layer is applied (existing paths).
  void validate_final() const;

  // The resolved configuration as nested block YAML, each key preceded by its help.
  std::string to_yaml(bool with_help = true) const;
  // One `key=value` line per option (values as `--set` takes them), in declaration order.
  std::string to_assignments() const;
  // One line per option: key, type, default, help.
  std::string describe() const;
  std::vector<std::string> keys() const;

  // "a | b | c".
  static std::string alternatives(const std::vector<std::string>& names);
  // A UsageError at `where`: `key` must be one of `names`, got `value`.
  [[noreturn]] static void not_one_of(const std::string& key, const std::vector<std::string>& names,
                                      const std::string& value, const std::string& where);

 private:
  struct Option {
    std::string key, help, type_name, default_text, source = "default";
    std::function<void(const YAML::Node&, const std::string& where)> assign;
    std::function<YAML::Node()> value;
    std::function<void(const std::string& where)> validate_final;
  };
  void add_option(std::unique_ptr<Option> option);
  void apply_node(const std::string& prefix, const YAML::Node& node, const std::string& source);
  bool is_section(const std::string& path) const;
  [[noreturn]] void unknown_key(const std::string& path, const std::string& where) const;

  std::vector<std::unique_ptr<Option>> options_;  // declaration order
  std::map<std::string, Option*> by_key_;
};

// "file:line" for a node from `source`.
std::string where(const std::string& source, const YAML::Node& node);
// Edit distance, for "did you mean".
size_t edit_distance(const std::string& a, const std::string& b);

}  // namespace ms::config
