// A YAML config file and --set overrides: the input's first line "---" splits the file
// (before) from the overrides (after, one "key=value" per line).
#include "train/run_config.h"
#include "tests/fuzz/fuzz_input.h"

MS_FUZZ_TARGET(config) {
  const std::string text = ms::fuzz::as_bytes(data, size);
  const size_t split = text.find("\n---\n");
  const std::string yaml = text.substr(0, split);
  std::vector<std::string> overrides;
  if (split != std::string::npos) {
    const std::string rest = text.substr(split + 5);
    ms::fuzz::for_each_line(reinterpret_cast<const uint8_t*>(rest.data()), rest.size(),
                            [&](const std::string& line, int) { overrides.push_back(line); });
  }
  const auto file = ms::fuzz::as_file(reinterpret_cast<const uint8_t*>(yaml.data()), yaml.size(), "config.yaml");
  return ms::fuzz::refused_cleanly([&] { ms::train::load_config(file, overrides); });
}
