#include "src/config/schema.h"

#include <algorithm>
#include <charconv>
#include <cmath>
#include <filesystem>
#include <regex>
#include <sstream>

#include "src/util/error.h"

namespace ms::config {
namespace {

template <typename T>
struct TypeInfo;

template <>
struct TypeInfo<bool> {
  static const char* name() { return "a boolean (true/false)"; }
  static const char* plural() { return "booleans"; }
  static std::optional<bool> parse(const std::string& s) {
    if (s == "true" || s == "True" || s == "TRUE") return true;
    if (s == "false" || s == "False" || s == "FALSE") return false;
    return std::nullopt;
  }
};

template <typename Int>
std::optional<Int> parse_integer(const std::string& s) {
  Int value{};
  auto [end, ec] = std::from_chars(s.data(), s.data() + s.size(), value);
  if (ec != std::errc() || end != s.data() + s.size()) return std::nullopt;
  return value;
}

template <>
struct TypeInfo<int> {
  static const char* name() { return "an integer"; }
  static const char* plural() { return "integers"; }
  static std::optional<int> parse(const std::string& s) { return parse_integer<int>(s); }
};

template <>
struct TypeInfo<int64_t> {
  static const char* name() { return "an integer"; }
  static const char* plural() { return "integers"; }
  static std::optional<int64_t> parse(const std::string& s) { return parse_integer<int64_t>(s); }
};

template <>
struct TypeInfo<double> {
  static const char* name() { return "a number"; }
  static const char* plural() { return "numbers"; }
  static std::optional<double> parse(const std::string& s) {
    if (s.empty()) return std::nullopt;
    char* end = nullptr;
    double v = std::strtod(s.c_str(), &end);
    if (end != s.c_str() + s.size() || !std::isfinite(v)) return std::nullopt;
    return v;
  }
};

template <>
struct TypeInfo<std::string> {
  static const char* name() { return "a string"; }
  static const char* plural() { return "strings"; }
  static std::optional<std::string> parse(const std::string& s) { return s; }
};

template <typename T>
std::string to_text(const T& v) {
  if constexpr (std::is_same_v<T, bool>) return v ? "true" : "false";
  else if constexpr (std::is_same_v<T, std::string>) return v;
  else if constexpr (std::is_same_v<T, double>) {
    // The shortest text that reads back as the same double: 0.99, not 0.98999999999999999;
    // and 20, not 2e+01, where the value is of a size written out in full.
    const bool plain = v == 0 || (std::abs(v) >= 1e-4 && std::abs(v) < 1e15);
    std::string s;
    for (int precision = 1; precision <= 17; ++precision) {
      std::ostringstream out;
      out.precision(precision);
      out << v;
      s = out.str();
      if (std::strtod(s.c_str(), nullptr) == v && (!plain || s.find('e') == std::string::npos)) break;
    }
    // Keep a float a float when read back ("1" would still parse, but say what it is).
    if (s.find_first_of(".eEn") == std::string::npos) s += ".0";
    return s;
  } else return std::to_string(v);
}

template <typename T>
struct Codec {  // scalars
  static const std::string type_name() { return TypeInfo<T>::name(); }
  static T decode(const YAML::Node& node, const std::string& key, const std::string& where) {
    if (!node.IsScalar())
      throw UsageError(where + ": key '" + key + "' expects " + type_name() + ", got a " +
                       (node.IsMap() ? "map" : node.IsSequence() ? "list" : "null value"));
    auto parsed = TypeInfo<T>::parse(node.Scalar());
    if (!parsed)
      throw UsageError(where + ": key '" + key + "' expects " + type_name() + ", got '" + node.Scalar() + "'");
    return *parsed;
  }
  static YAML::Node encode(const T& v) { return YAML::Node(to_text(v)); }
  static std::string text(const T& v) { return to_text(v); }
};

template <typename T>
struct Codec<std::vector<T>> {
  static const std::string type_name() { return std::string("a list of ") + TypeInfo<T>::plural(); }
  static std::vector<T> decode(const YAML::Node& node, const std::string& key, const std::string& where) {
    if (!node.IsSequence())
      throw UsageError(where + ": key '" + key + "' expects " + type_name() + " like [1, 2]");
    std::vector<T> out;
    for (size_t i = 0; i < node.size(); ++i)
      out.push_back(Codec<T>::decode(node[i], key + "[" + std::to_string(i) + "]", where));
    return out;
  }
  static YAML::Node encode(const std::vector<T>& v) {
    YAML::Node n(YAML::NodeType::Sequence);
    for (const auto& x : v) n.push_back(to_text(x));
    return n;
  }
  static std::string text(const std::vector<T>& v) {
    std::string s = "[";
    for (size_t i = 0; i < v.size(); ++i) s += (i ? ", " : "") + to_text(v[i]);
    return s + "]";
  }
};

template <typename T>
void check_constraint(const T& v, const Constraint<T>& c, const std::string& key, const std::string& where) {
  if constexpr (std::is_arithmetic_v<T> && !std::is_same_v<T, bool>) {
    if ((c.min && v < *c.min) || (c.max && v > *c.max)) {
      std::string range = "[" + (c.min ? to_text(*c.min) : std::string("-inf")) + ", " +
                          (c.max ? to_text(*c.max) : std::string("inf")) + "]";
      throw UsageError(where + ": key '" + key + "' must be in " + range + ", got " + to_text(v));
    }
  } else if constexpr (std::is_same_v<T, std::string>) {
    if (!c.one_of.empty() && std::find(c.one_of.begin(), c.one_of.end(), v) == c.one_of.end())
      Schema::not_one_of(key, c.one_of, v, where);
    if (!c.pattern.empty() && !std::regex_match(v, std::regex(c.pattern)))
      throw UsageError(where + ": key '" + key + "' must be " + c.pattern_help + ", got '" + v + "'");
  }
}

}  // namespace

std::string where(const std::string& source, const YAML::Node& node) {
  const YAML::Mark mark = node.Mark();
  if (mark.line < 0) return source;
  return source + ":" + std::to_string(mark.line + 1);
}

size_t edit_distance(const std::string& a, const std::string& b) {
  std::vector<size_t> row(b.size() + 1);
  for (size_t j = 0; j <= b.size(); ++j) row[j] = j;
  for (size_t i = 1; i <= a.size(); ++i) {
    size_t diagonal = row[0];
    row[0] = i;
    for (size_t j = 1; j <= b.size(); ++j) {
      size_t up = row[j];
      row[j] = std::min({row[j] + 1, row[j - 1] + 1, diagonal + (a[i - 1] != b[j - 1])});
      diagonal = up;
    }
  }
  return row[b.size()];
}

void Schema::not_one_of(const std::string& key, const std::vector<std::string>& names, const std::string& value,
                        const std::string& where) {
  throw UsageError(where + ": key '" + key + "' must be one of " + alternatives(names) + ", got '" + value + "'");
}

std::string Schema::alternatives(const std::vector<std::string>& names) {
  std::string text;
  for (const auto& name : names) text += (text.empty() ? "" : " | ") + name;
  return text;
}

void Schema::add_option(std::unique_ptr<Option> option) {
  if (by_key_.count(option->key)) throw std::logic_error("config option declared twice: " + option->key);
  by_key_[option->key] = option.get();
  options_.push_back(std::move(option));
}

template <typename T>
void Schema::add(const std::string& key, T* field, const std::string& help, Constraint<T> constraint) {
  auto option = std::make_unique<Option>();
  option->key = key;
  option->help = help;
  option->type_name = Codec<T>::type_name();
  option->default_text = Codec<T>::text(*field);
  option->assign = [field, constraint, key](const YAML::Node& node, const std::string& at) {
    T value = Codec<T>::decode(node, key, at);
    check_constraint(value, constraint, key, at);
    *field = value;
  };
  option->value = [field] { return Codec<T>::encode(*field); };
  option->validate_final = [field, constraint, key](const std::string& at) {
    if constexpr (std::is_same_v<T, std::string>) {
      if (constraint.existing_path && !field->empty() && !std::filesystem::exists(*field))
        throw UsageError(at + ": key '" + key + "' names '" + *field + "', which does not exist");
    }
  };
  add_option(std::move(option));
}

void Schema::declare(const std::string& key, bool* field, const std::string& help, const Constraint<bool>& c) {
  add(key, field, help, c);
}
void Schema::declare(const std::string& key, int* field, const std::string& help, const Constraint<int>& c) {
  add(key, field, help, c);
}
void Schema::declare(const std::string& key, int64_t* field, const std::string& help, const Constraint<int64_t>& c) {
  add(key, field, help, c);
}
void Schema::declare(const std::string& key, double* field, const std::string& help, const Constraint<double>& c) {
  add(key, field, help, c);
}
void Schema::declare(const std::string& key, std::string* field, const std::string& help,
                     const Constraint<std::string>& c) {
  add(key, field, help, c);
}
void Schema::declare(const std::string& key, std::vector<int64_t>* field, const std::string& help,
                     const Constraint<std::vector<int64_t>>& c) {
  add(key, field, help, c);
}

void Schema::declare_choice(const std::string& key, const std::string& help, const std::vector<std::string>& names,
                            std::function<std::string()> get, std::function<bool(const std::string&)> set) {
  auto option = std::make_unique<Option>();
  option->key = key;
  option->help = help;
  option->type_name = "one of " + alternatives(names);
  option->default_text = get();
  option->assign = [set, names, key](const YAML::Node& node, const std::string& at) {
    const std::string value = node.IsScalar() ? node.Scalar() : std::string("a non-scalar value");
    if (!set(value)) not_one_of(key, names, value, at);
  };
  option->value = [get] { return YAML::Node(get()); };
  option->validate_final = [](const std::string&) {};
  add_option(std::move(option));
}

bool Schema::is_section(const std::string& path) const {
  auto it = by_key_.lower_bound(path + ".");
  return it != by_key_.end() && it->first.compare(0, path.size() + 1, path + ".") == 0;
}

void Schema::unknown_key(const std::string& path, const std::string& at) const {
  std::string best;
  size_t best_distance = std::string::npos;
  for (const auto& [key, option] : by_key_) {
    // Compare with every key and with every section prefix of it.
    for (size_t dot = 0; dot != std::string::npos;) {
      dot = key.find('.', dot + 1);
      std::string candidate = key.substr(0, dot);
      size_t d = edit_distance(path, candidate);
      if (d < best_distance) { best_distance = d; best = candidate; }
    }
  }
  std::string message = at + ": unknown key '" + path + "'";
  if (!best.empty() && best_distance <= std::max<size_t>(2, path.size() / 3))
    message += " (did you mean '" + best + "'?)";
  else
    message += " (motionstream config --keys lists every key)";
  throw UsageError(message);
}

void Schema::apply_node(const std::string& prefix, const YAML::Node& node, const std::string& source) {
  for (const auto& entry : node) {
    const std::string name = entry.first.Scalar();
    const std::string path = prefix.empty() ? name : prefix + "." + name;
    const std::string at = where(source, entry.first);
    if (auto it = by_key_.find(path); it != by_key_.end()) {
      it->second->assign(entry.second, at);
      it->second->source = at;
    } else if (is_section(path)) {
      if (!entry.second.IsMap()) throw UsageError(at + ": key '" + path + "' is a section and expects a map");
      apply_node(path, entry.second, source);
    } else {
      unknown_key(path, at);
    }
  }
}

void Schema::apply_yaml(const YAML::Node& root, const std::string& source) {
  if (!root || root.IsNull()) return;
  if (!root.IsMap()) throw UsageError(source + ": a config file must be a map of keys");
  apply_node("", root, source);
}

void Schema::apply_override(const std::string& assignment) {
  const size_t eq = assignment.find('=');
  const std::string at = "--set " + assignment;
  if (eq == std::string::npos || eq == 0) throw UsageError(at + ": expected key=value");
  const std::string key = assignment.substr(0, eq);
  YAML::Node value;
  try {
    value = YAML::Load(assignment.substr(eq + 1));
  } catch (const YAML::Exception& e) {
    throw UsageError(at + ": value is not valid YAML: " + e.msg);
  }
  auto it = by_key_.find(key);
  if (it == by_key_.end()) {
    if (is_section(key)) throw UsageError(at + ": '" + key + "' is a section; set one of its keys");
    unknown_key(key, at);
  }
  // An empty value means the empty string, not null.
  it->second->assign(value.IsNull() ? YAML::Node(std::string()) : value, at);
  it->second->source = at;
}

void Schema::validate_final() const {
  for (const auto& option : options_) option->validate_final(option->source);
}

std::vector<std::string> Schema::keys() const {
  std::vector<std::string> out;
  for (const auto& o : options_) out.push_back(o->key);
  return out;
}

namespace {
// A value in YAML flow form (scalars quoted only when needed, lists as [a, b]).
std::string flow(const YAML::Node& value) {
  YAML::Emitter out;
  out << YAML::Flow << value;
  return out.c_str();
}
}  // namespace

std::string Schema::to_yaml(bool with_help) const {
  // Declaration order; a section header is written when the key path enters it.
  std::ostringstream out;
  std::vector<std::string> open;
  for (const auto& option : options_) {
    std::vector<std::string> parts;
    std::stringstream in(option->key);
    for (std::string part; std::getline(in, part, '.');) parts.push_back(part);
    size_t common = 0;
    while (common < open.size() && common + 1 < parts.size() && open[common] == parts[common]) ++common;
    open.resize(common);
    for (size_t i = common; i + 1 < parts.size(); ++i) {
      out << std::string(2 * i, ' ') << parts[i] << ":\n";
      open.push_back(parts[i]);
    }
    const std::string indent(2 * (parts.size() - 1), ' ');
    if (with_help) out << indent << "# " << option->help << "\n";
    out << indent << parts.back() << ": " << flow(option->value()) << "\n";
  }
  return out.str();
}

std::string Schema::to_assignments() const {
  std::string out;
  for (const auto& option : options_) out += option->key + "=" + flow(option->value()) + "\n";
  return out;
}

std::string Schema::describe() const {
  std::ostringstream out;
  for (const auto& o : options_)
    out << o->key << "  (" << o->type_name << ", default " << (o->default_text.empty() ? "\"\"" : o->default_text)
        << ")\n    " << o->help << "\n";
  return out.str();
}

template void Schema::add<bool>(const std::string&, bool*, const std::string&, Constraint<bool>);
template void Schema::add<int>(const std::string&, int*, const std::string&, Constraint<int>);
template void Schema::add<int64_t>(const std::string&, int64_t*, const std::string&, Constraint<int64_t>);
template void Schema::add<double>(const std::string&, double*, const std::string&, Constraint<double>);
template void Schema::add<std::string>(const std::string&, std::string*, const std::string&, Constraint<std::string>);
template void Schema::add<std::vector<int64_t>>(const std::string&, std::vector<int64_t>*, const std::string&,
                                                Constraint<std::vector<int64_t>>);

}  // namespace ms::config
