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

#include "src/util/choice_names.h"

namespace ms::config {

// What a value must satisfy beyond its type.
template <typename T>
struct Constraint {
  std::optional<T> min, max;            // numbers: inclusive bounds
  std::vector<std::string> one_of;      // strings: the allowed values
  std::string pattern;                  // strings: an ECMAScript regex the value must match
  std::string pattern_help;             // how to describe `pattern` in an error
  bool existing_path = false;           // strings: a file or folder that must exist (if non-empty)
};

class Schema {
 public:
  // Declares `key` (dotted path) bound to `field`; the field's current value is the
  // default (the initial value its Options struct gives it).
  template <typename T>
  void add(const std::string& key, T* field, const std::string& help, Constraint<T> constraint = {});
  // The same for an enum field written as one of `names` (name, value).
  template <typename E>
  void add_choice(const std::string& key, E* field, const std::vector<std::pair<std::string, E>>& names,
                  const std::string& help);

  // Applies every key of a YAML map (nested maps are sections); `source` is the file
  // name used in messages. A top-level `base:` is not handled here (see loader).
  void apply_yaml(const YAML::Node& root, const std::string& source);
  // Applies one `key=value` override (value parsed as YAML).
  void apply_override(const std::string& assignment);
  // Checks that run once every layer is applied (existing paths).
  void validate_final() const;

  // The resolved configuration as nested block YAML, each key preceded by its help.
  std::string to_yaml(bool with_help = true) const;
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

template <typename E>
void Schema::add_choice(const std::string& key, E* field, const std::vector<std::pair<std::string, E>>& names,
                        const std::string& help) {
  const auto name_of = [names, key](E value) {
    if (const std::string* name = choice_name(names, value)) return *name;
    throw std::logic_error("config option " + key + ": a value without a name");
  };
  auto option = std::make_unique<Option>();
  option->key = key;
  option->help = help;
  const std::vector<std::string> all = choice_names(names);
  option->type_name = "one of " + alternatives(all);
  option->default_text = name_of(*field);
  option->assign = [field, names, all, key](const YAML::Node& node, const std::string& at) {
    const std::string value = node.IsScalar() ? node.Scalar() : std::string("a non-scalar value");
    const E* chosen = choice_value(names, value);
    if (!chosen) not_one_of(key, all, value, at);
    *field = *chosen;
  };
  option->value = [field, name_of] { return YAML::Node(name_of(*field)); };
  option->validate_final = [](const std::string&) {};
  add_option(std::move(option));
}

// "file:line" for a node from `source`.
std::string where(const std::string& source, const YAML::Node& node);
// Edit distance, for "did you mean".
size_t edit_distance(const std::string& a, const std::string& b);

}  // namespace ms::config
