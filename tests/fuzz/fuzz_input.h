// What every fuzz target shares (scripts/fuzz.sh runs them). A parser meets bad input
// with the project's clear refusal, a DataError or UsageError naming the file, key or
// line; anything else (another exception, a crash, a sanitizer finding, a hang, an
// allocation past libFuzzer's -rss_limit_mb) escapes and is reported as a finding.
//
// MS_FUZZ_TARGET(name) { body } defines and registers the target's function: fuzz_<name>
// (its file with fuzz_main.cpp) hands it to libFuzzer, and the test suite runs it on
// every committed input of tests/fuzz/corpus/<name>, the regression-* inputs that once
// failed among them (tests/fuzz_corpus_test.cpp). A target whose seed input only the
// project's own writer can make registers a SeedWriter too (MS_FUZZ_WRITE_SEED=FILE).
#pragma once
#include <cstddef>
#include <cstdint>
#include <filesystem>
#include <fstream>
#include <map>
#include <string>

#include "src/util/error.h"
#include "src/util/files.h"

namespace ms::fuzz {

using Target = int (*)(const uint8_t* data, size_t size);

inline std::map<std::string, Target>& targets() {
  static std::map<std::string, Target> all;
  return all;
}

using SeedWriter = void (*)(const std::filesystem::path& file);

inline std::map<std::string, SeedWriter>& seed_writers() {
  static std::map<std::string, SeedWriter> all;
  return all;
}

struct Registration {
  Registration(const char* name, Target target) { targets()[name] = target; }
  Registration(const char* name, SeedWriter writer) { seed_writers()[name] = writer; }
};

template <typename Parse>
int refused_cleanly(Parse&& parse) {
  try {
    parse();
  } catch (const DataError&) {
  } catch (const UsageError&) {
  }
  return 0;
}

inline std::string as_bytes(const uint8_t* data, size_t size) {
  return std::string(reinterpret_cast<const char*>(data), size);
}

// The input as a file named `name` (readers that take a path), in a scratch folder of
// this process.
inline std::filesystem::path as_file(const uint8_t* data, size_t size, const std::string& name) {
  static const ScratchDirectory scratch("ms_fuzz");
  const auto path = scratch.path() / name;
  std::ofstream(path, std::ios::binary | std::ios::trunc).write(reinterpret_cast<const char*>(data), size);
  return path;
}

// The input's lines, without their '\n'.
template <typename Each>
void for_each_line(const uint8_t* data, size_t size, Each&& each) {
  const std::string text = as_bytes(data, size);
  size_t start = 0;
  int number = 1;
  while (start <= text.size()) {
    size_t end = text.find('\n', start);
    if (end == std::string::npos) end = text.size();
    each(text.substr(start, end - start), number++);
    start = end + 1;
  }
}

}  // namespace ms::fuzz

#define MS_FUZZ_TARGET(name)                                                            \
  static int fuzz_##name(const uint8_t* data, size_t size);                             \
  static const ms::fuzz::Registration fuzz_registration_##name(#name, &fuzz_##name);    \
  static int fuzz_##name(const uint8_t* data, size_t size)
