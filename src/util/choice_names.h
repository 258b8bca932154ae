// The names a config or an option writes for an enum's values, from the (name, value) list
// that declares the choice (model::kPrecisions, kernels::kKernelChoices, ...).
#pragma once
#include <string>
#include <utility>
#include <vector>

namespace ms {

// The name of `value` in `names`, or nullptr where it has none.
template <typename E>
const std::string* choice_name(const std::vector<std::pair<std::string, E>>& names, E value) {
  for (const auto& [name, v] : names)
    if (v == value) return &name;
  return nullptr;
}

// The value named `name` in `names`, or nullptr where none is.
template <typename E>
const E* choice_value(const std::vector<std::pair<std::string, E>>& names, const std::string& name) {
  for (const auto& [n, value] : names)
    if (n == name) return &value;
  return nullptr;
}

// Every name, in the list's order.
template <typename E>
std::vector<std::string> choice_names(const std::vector<std::pair<std::string, E>>& names) {
  std::vector<std::string> all;
  for (const auto& entry : names) all.push_back(entry.first);
  return all;
}

}  // namespace ms
