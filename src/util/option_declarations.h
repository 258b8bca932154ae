// How a component declares its configurable options, once, beside its fields (Marian's
// rule: each option has one declaration). An Options struct's declare() names each
// field's key, help and range; the field's initial value is its default. The config
// layer's Schema receives the declarations and reads config files and --set overrides
// into the fields; a component needs nothing but this header to declare.
#pragma once
#include <cstdint>
#include <functional>
#include <optional>
#include <stdexcept>
#include <string>
#include <utility>
#include <vector>

#include "src/util/choice_names.h"

namespace ms {

// What a value must satisfy beyond its type.
template <typename T>
struct Constraint {
  std::optional<T> min, max;        // numbers: inclusive bounds
  std::vector<std::string> one_of;  // strings: the allowed values
  std::string pattern;              // strings: an ECMAScript regex the value must match
  std::string pattern_help;         // how to describe `pattern` in an error
  bool existing_path = false;       // strings: a file or folder that must exist (if non-empty)
};

// What receives the declarations (config::Schema). Keys are whole dotted paths.
class OptionSink {
 public:
  virtual ~OptionSink() = default;
  virtual void declare(const std::string& key, bool* field, const std::string& help, const Constraint<bool>& c) = 0;
  virtual void declare(const std::string& key, int* field, const std::string& help, const Constraint<int>& c) = 0;
  virtual void declare(const std::string& key, int64_t* field, const std::string& help,
                       const Constraint<int64_t>& c) = 0;
  virtual void declare(const std::string& key, double* field, const std::string& help,
                       const Constraint<double>& c) = 0;
  virtual void declare(const std::string& key, std::string* field, const std::string& help,
                       const Constraint<std::string>& c) = 0;
  virtual void declare(const std::string& key, std::vector<int64_t>* field, const std::string& help,
                       const Constraint<std::vector<int64_t>>& c) = 0;
  // An enum field written as one of `names`: `get` gives the field's name, `set` sets it
  // from a name and answers false for a name that is not one of them.
  virtual void declare_choice(const std::string& key, const std::string& help, const std::vector<std::string>& names,
                              std::function<std::string()> get, std::function<bool(const std::string&)> set) = 0;
};

// The declarations of one section of a config ("tokenizer.", or the top level).
class OptionDeclarations {
 public:
  explicit OptionDeclarations(OptionSink& sink, std::string prefix = {}) : sink_(&sink), prefix_(std::move(prefix)) {}

  // The section `name` inside this one.
  OptionDeclarations section(const std::string& name) const { return OptionDeclarations(*sink_, prefix_ + name + "."); }

  template <typename T>
  void add(const std::string& key, T* field, const std::string& help, Constraint<T> constraint = {}) const {
    sink_->declare(prefix_ + key, field, help, constraint);
  }

  template <typename E>
  void add_choice(const std::string& key, E* field, const std::vector<std::pair<std::string, E>>& names,
                  const std::string& help) const {
    const std::string full_key = prefix_ + key;
    sink_->declare_choice(
        full_key, help, choice_names(names),
        [field, names, full_key] {
          if (const std::string* name = choice_name(names, *field)) return *name;
          throw std::logic_error("config option " + full_key + ": a value without a name");
        },
        [field, names](const std::string& name) {
          const E* value = choice_value(names, name);
          if (value) *field = *value;
          return value != nullptr;
        });
  }

 private:
  OptionSink* sink_;
  std::string prefix_;
};

}  // namespace ms
