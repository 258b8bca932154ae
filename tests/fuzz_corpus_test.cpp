// Every committed fuzz input (tests/fuzz/corpus/<target>/*, among them the regression-*
// inputs that once made a parser fail) goes through its target as libFuzzer ran it: each
// parser reads it or refuses it with a DataError or UsageError, never anything else. The
// targets are compiled into this suite (tests/fuzz/fuzz_input.h); built with
// scripts/sanitize.sh, the sanitizers watch every input too.
#include <gtest/gtest.h>

#include <filesystem>

#include "src/util/files.h"
#include "tests/fuzz/fuzz_input.h"
#include "tests/test_support.h"

namespace ms::fuzz {
namespace {

namespace fs = std::filesystem;

TEST(FuzzCorpus, EveryCommittedInputIsReadOrRefusedCleanly) {
  const std::vector<std::string> expected = {"babel_json", "bvh",     "caption_line", "checkpoint", "config",
                                             "npy",        "packed",  "pickle",       "prompts"};
  std::vector<std::string> registered;
  for (const auto& entry : targets()) registered.push_back(entry.first);
  ASSERT_EQ(registered, expected);
  for (const auto& [name, target] : targets()) {
    const fs::path dir = test::source_dir() / "tests" / "fuzz" / "corpus" / name;
    ASSERT_TRUE(fs::is_directory(dir)) << dir;
    int inputs = 0;
    for (const auto& file : fs::directory_iterator(dir)) {
      const std::string bytes = read_file(file.path());
      SCOPED_TRACE(file.path().string());
      EXPECT_NO_THROW(target(reinterpret_cast<const uint8_t*>(bytes.data()), bytes.size()));
      ++inputs;
    }
    EXPECT_GE(inputs, 1) << name << ": no committed input";
  }
}

}  // namespace
}  // namespace ms::fuzz
