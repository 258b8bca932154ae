// The name a config writes for an enum value, from the (name, value) list that declares
// the choice (model::kPrecisions, kernels::kKernelChoices, ...).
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

}  // namespace ms
