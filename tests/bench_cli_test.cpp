// The benchmark commands leave a user's run directory as it was: they work in a scratch
// directory of their own and remove it.
#include <fstream>

#include "src/util/files.h"

#include "tests/test_support.h"

namespace ms {
namespace {

TEST(BenchCli, StreamNeverTouchesTheRunDirectory) {
  test::ScratchDir dir("bench_stream");
  const std::filesystem::path run = dir / "run";
  std::filesystem::create_directories(run / "text");
  { std::ofstream(run / "text" / "vocabulary.json") << "[\"kept\"]\n"; }
  auto bench = test::run_cli("bench stream --config " + (test::source_dir() / "configs/tiny.yaml").string() +
                             " --run-dir " + run.string() + " --instructions 2 --seconds 1 --json " +
                             (dir / "bench.json").string());
  ASSERT_EQ(bench.exit_code, 0) << bench.output;
  EXPECT_EQ(read_file(run / "text" / "vocabulary.json"), "[\"kept\"]\n");
  size_t entries = 0;
  for (auto it = std::filesystem::recursive_directory_iterator(run); it != std::filesystem::recursive_directory_iterator(); ++it)
    ++entries;
  EXPECT_EQ(entries, 2u) << "only text/ and its vocabulary.json";
  EXPECT_NE(read_file(dir / "bench.json").find("latency_p50_s"), std::string::npos);
}

}  // namespace
}  // namespace ms
