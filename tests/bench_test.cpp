// The benchmark library below the `bench` commands: its quantiles, and a streaming
// benchmark run from a program, without the CLI.
#include "src/bench/measures.h"
#include "src/bench/stream_benchmark.h"

#include <gtest/gtest.h>

#include <algorithm>
#include <vector>

#include "tests/test_support.h"

namespace ms {
namespace {

TEST(Bench, PercentilesInterpolateBetweenNeighbours) {
  EXPECT_DOUBLE_EQ(bench::percentile({3, 1, 2}, 0.5), 2);
  EXPECT_DOUBLE_EQ(bench::percentile({4, 1, 3, 2}, 0.5), 2.5);
  EXPECT_DOUBLE_EQ(bench::percentile({5}, 0.95), 5);
  std::vector<double> hundred;
  for (int i = 100; i >= 0; --i) hundred.push_back(i);
  EXPECT_DOUBLE_EQ(bench::percentile(hundred, 0.95), 95);
  EXPECT_DOUBLE_EQ(bench::percentile(hundred, 0), 0);
  EXPECT_DOUBLE_EQ(bench::percentile(hundred, 1), 100);
}

TEST(Bench, AStreamBenchmarkTimesEveryInstructionAgainstItsBound) {
  test::ScratchDir dir("bench_stream_library");
  const train::RunConfig c = test::tiny_config(dir / "run");
  bench::StreamBenchmarkOptions options;
  options.instructions = 3;
  options.seconds = 1;
  const nlohmann::json report = bench::benchmark_stream(c, c10::Device(c10::kCPU), options);

  const std::vector<double> latencies = report.at("latency_s").get<std::vector<double>>();
  ASSERT_EQ(latencies.size(), 3u);
  EXPECT_GT(*std::min_element(latencies.begin(), latencies.end()), 0);
  EXPECT_DOUBLE_EQ(report.at("latency_p50_s").get<double>(), bench::percentile(latencies, 0.5));
  EXPECT_GT(report.at("compute_bound_s").get<double>(), 0);
  EXPECT_DOUBLE_EQ(report.at("p50_over_bound").get<double>(),
                   report.at("latency_p50_s").get<double>() / report.at("compute_bound_s").get<double>());
  EXPECT_EQ(report.at("instructions").get<int64_t>(), 3);
  EXPECT_EQ(report.at("latency_by_instruction_s").at("1").get<double>(), latencies.front());
}

}  // namespace
}  // namespace ms
