// The benchmark commands leave a user's run directory as it was: they work in a scratch
// directory of their own and remove it. `bench stream` reports every latency, their
// medians and its kernels' time, and runs with its precision's thread policy; `bench eval`
// runs the whole protocol and counts what it generated.
#include <dlfcn.h>

#include <algorithm>
#include <fstream>
#include <limits>
#include <sstream>
#include <string>
#include <vector>
#include <nlohmann/json.hpp>
#include <torch/version.h>

#include "train/run_config.h"
#include "src/kernels/kernel_choice.h"
#include "src/util/files.h"

#include "tests/test_support.h"

namespace ms {
namespace {

namespace fs = std::filesystem;

// A run directory holding one file of the user's, then what a benchmark left in it.
class BenchCli : public ::testing::Test {
 protected:
  BenchCli() {
    fs::create_directories(run / "text");
    std::ofstream(run / "text" / "vocabulary.json") << "[\"kept\"]\n";
  }
  void expect_run_directory_untouched() const {
    EXPECT_EQ(read_file(run / "text" / "vocabulary.json"), "[\"kept\"]\n");
    size_t entries = 0;
    for (auto it = fs::recursive_directory_iterator(run); it != fs::recursive_directory_iterator(); ++it) ++entries;
    EXPECT_EQ(entries, 2u) << "only text/ and its vocabulary.json";
  }
  std::string tiny_config() const { return (test::source_dir() / "configs/tiny.yaml").string(); }

  test::ScratchDir dir{"bench"};
  fs::path run = dir / "run";
};

TEST_F(BenchCli, StreamNeverTouchesTheRunDirectory) {
  auto bench = test::run_cli("bench stream --config " + tiny_config() + " --run-dir " + run.string() +
                             " --instructions 2 --seconds 1 --json " + (dir / "bench.json").string());
  ASSERT_EQ(bench.exit_code, 0) << bench.output;
  expect_run_directory_untouched();
  const auto result = nlohmann::json::parse(read_file(dir / "bench.json"));
  EXPECT_TRUE(result.contains("latency_p50_s"));
  // What the numbers were measured with: this LibTorch, and its kernels as the test sees them.
  EXPECT_EQ(result["build"]["libtorch"], TORCH_VERSION);
  EXPECT_EQ(result["build"]["onednn_kernels"], kernels::kernel_support().onednn_products);
  EXPECT_EQ(result["build"]["cuda_devices"], torch::cuda::device_count());
}

// Every instruction's latency, the medians of nine around the 1st and the 10th (the window
// held inside the run), their ratio, and the time inside oneDNN's kernels: none in float32,
// where LibTorch's own products run, and part of the latency in bfloat16.
TEST_F(BenchCli, StreamReportsEachLatencyWindowMediansAndTheKernelsShare) {
  for (const std::string precision : {"bfloat16", "float32"}) {
    SCOPED_TRACE(precision);
    const fs::path json = dir / ("stream_" + precision + ".json");
    auto bench = test::run_cli("bench stream --config " + tiny_config() + " --run-dir " + run.string() +
                               " --instructions 12 --seconds 1 --set precision=" + precision + " --json " +
                               json.string());
    ASSERT_EQ(bench.exit_code, 0) << bench.output;
    const auto result = nlohmann::json::parse(read_file(json));
    const std::vector<double> latency = result["latency_s"].get<std::vector<double>>();
    ASSERT_EQ(latency.size(), 12u);
    EXPECT_EQ(result["latency_by_instruction_s"]["1"].get<double>(), latency[0]);
    EXPECT_EQ(result["latency_by_instruction_s"]["10"].get<double>(), latency[9]);
    const auto median_of_nine = [&](size_t begin) {
      std::vector<double> window(latency.begin() + static_cast<long>(begin), latency.begin() + static_cast<long>(begin) + 9);
      std::nth_element(window.begin(), window.begin() + 4, window.end());
      return window[4];
    };
    EXPECT_EQ(result["latency_window_p50_s"]["1"].get<double>(), median_of_nine(0));
    EXPECT_EQ(result["latency_window_p50_s"]["10"].get<double>(), median_of_nine(3));  // the last nine
    EXPECT_FALSE(result["latency_window_p50_s"].contains("50"));
    EXPECT_DOUBLE_EQ(result["latency_last_over_first"].get<double>(), median_of_nine(3) / median_of_nine(0));
    const double kernels = result["kernels_p50_s"].get<double>();
    if (result["precision"] == "bfloat16" && kernels::kernel_support().onednn_products) {
      EXPECT_GT(kernels, 0.0);
      EXPECT_LT(kernels, result["latency_p50_s"].get<double>());
    } else {
      EXPECT_EQ(kernels, 0.0);
    }
  }
}

// --kernels-off declines hooks of the kernel backend: with every streaming hook declined no
// kernel runs in bfloat16 (kernel time 0), and an unknown hook is refused with the names.
TEST_F(BenchCli, StreamDeclinesTheKernelHooksItIsTold) {
  const fs::path json = dir / "declined.json";
  auto bench = test::run_cli("bench stream --config " + tiny_config() + " --run-dir " + run.string() +
                             " --instructions 2 --seconds 1 --set precision=bfloat16 --kernels-off "
                             "products,blocks,attention,layer_norm,spans,decoding --json " + json.string());
  ASSERT_EQ(bench.exit_code, 0) << bench.output;
  const auto result = nlohmann::json::parse(read_file(json));
  EXPECT_EQ(result["kernels_off"], "products,blocks,attention,layer_norm,spans,decoding");
  EXPECT_EQ(result["kernels_p50_s"].get<double>(), 0.0);
  auto unknown = test::run_cli("bench stream --config " + tiny_config() + " --instructions 1 --kernels-off blocks,gemm");
  EXPECT_EQ(unknown.exit_code, 2);
  EXPECT_NE(unknown.output.find("no kernel hook 'gemm' (the hooks: products, blocks, attention"), std::string::npos)
      << unknown.output;
  // bench eval and bench train take the same option.
  for (const std::string command : {"bench eval --motions 32", "bench train --stage tokenizer --steps 1"}) {
    auto refused = test::run_cli(command + " --config " + tiny_config() + " --run-dir " + run.string() +
                                 " --kernels-off gemm");
    EXPECT_EQ(refused.exit_code, 2) << command;
    EXPECT_NE(refused.output.find("--kernels-off: no kernel hook 'gemm'"), std::string::npos) << refused.output;
  }
}

// More than one thread: the binary restarts itself with OMP_WAIT_POLICY=PASSIVE, and in
// bfloat16, or where OpenBLAS runs on OpenMP, with a short spin (GOMP_SPINCOUNT), where
// they are unset; a user's value stands.
TEST_F(BenchCli, StreamRunsWithTheThreadPolicyOfItsPrecision) {
  const auto run_with = [&](const std::string& precision, const std::string& launcher) {
    const fs::path json = dir / "environment.json";
    fs::remove(json);
    auto bench = test::run_cli("bench stream --config " + tiny_config() + " --run-dir " + run.string() +
                                   " --instructions 1 --seconds 1 --set threads=2 --set precision=" + precision +
                                   " --json " + json.string(),
                               launcher);
    EXPECT_EQ(bench.exit_code, 0) << bench.output;
    return nlohmann::json::parse(read_file(json));
  };
  const std::string unset = "env -u OMP_WAIT_POLICY -u GOMP_SPINCOUNT";
  // The OpenBLAS this process and the binary load (scripts/setup.sh picks its OpenMP
  // build): on OpenMP's threads its float32 products spin too.
  using GetParallel = int (*)();
  const auto blas_parallel = reinterpret_cast<GetParallel>(dlsym(RTLD_DEFAULT, "openblas_get_parallel"));
  const bool blas_on_openmp = blas_parallel && blas_parallel() == 2;
  for (const std::string precision : {"float32", "bfloat16"}) {
    SCOPED_TRACE(precision);
    const nlohmann::json result = run_with(precision, unset);
    EXPECT_EQ(result["thread_environment"]["OMP_WAIT_POLICY"], "PASSIVE");
    // The precision it ran in: bfloat16 falls back to float32 where the CPU has no fast one.
    if (result["precision"] == "bfloat16" || blas_on_openmp)
      EXPECT_EQ(result["thread_environment"]["GOMP_SPINCOUNT"], "10000");
    else
      EXPECT_TRUE(result["thread_environment"]["GOMP_SPINCOUNT"].is_null());
  }
  const nlohmann::json chosen = run_with("bfloat16", "env OMP_WAIT_POLICY=ACTIVE GOMP_SPINCOUNT=5");
  EXPECT_EQ(chosen["thread_environment"]["OMP_WAIT_POLICY"], "ACTIVE");
  EXPECT_EQ(chosen["thread_environment"]["GOMP_SPINCOUNT"], "5");
}

// --profile: LibTorch's operators of the timed instructions, ranked by calls × median self time.
TEST_F(BenchCli, StreamProfileListsEachOperatorRankedByItsTypicalTime) {
  const fs::path table = dir / "profile.tsv";
  auto bench = test::run_cli("bench stream --config " + tiny_config() + " --run-dir " + run.string() +
                             " --instructions 2 --seconds 1 --profile " + table.string());
  ASSERT_EQ(bench.exit_code, 0) << bench.output;
  expect_run_directory_untouched();
  std::istringstream lines(read_file(table));
  std::string line;
  std::getline(lines, line);
  EXPECT_EQ(line, "operator\tinput shapes\tcalls per instruction\tmedian self us\ttypical self ms per instruction\t"
                  "summed self ms per instruction");
  double previous = std::numeric_limits<double>::infinity();
  bool layer_norm = false;
  size_t rows = 0;
  for (; std::getline(lines, line); ++rows) {
    std::vector<std::string> cells;
    std::istringstream row(line);
    for (std::string cell; std::getline(row, cell, '\t');) cells.push_back(cell);
    ASSERT_EQ(cells.size(), 6u) << line;
    const double calls = std::stod(cells[2]), median_us = std::stod(cells[3]), typical_ms = std::stod(cells[4]);
    EXPECT_GT(calls, 0.0) << line;
    // Equal up to the cells' printed roundings: calls to 0.1, the median to 0.01 µs, the
    // typical time to 0.001 ms (a 0.12 µs median of 160 calls may be 18.0 µs, not 19.2).
    const double rounding_ms = 5e-4 + (calls * 0.005 + median_us * 0.05) / 1e3;
    EXPECT_NEAR(typical_ms, calls * median_us / 1e3, rounding_ms * (1 + 1e-9)) << line;
    EXPECT_LE(typical_ms, previous) << line;
    previous = typical_ms;
    layer_norm = layer_norm || cells[0] == "aten::native_layer_norm";
  }
  EXPECT_GT(rows, 10u);
  EXPECT_TRUE(layer_norm) << "the transformers' layer norms";
  const auto nowhere = test::run_cli("bench stream --config " + tiny_config() + " --instructions 1 --profile " +
                                     (dir / "missing" / "profile.tsv").string());
  EXPECT_EQ(nowhere.exit_code, 2);
  EXPECT_NE(nowhere.output.find((dir / "missing").string()), std::string::npos) << nowhere.output;
}

TEST_F(BenchCli, EvalRunsTheWholeProtocolOnTheAskedTestSize) {
  auto bench = test::run_cli("bench eval --config " + tiny_config() + " --run-dir " + run.string() +
                             " --motions 70 --repeats 2 --json " + (dir / "bench.json").string());
  ASSERT_EQ(bench.exit_code, 0) << bench.output;
  expect_run_directory_untouched();
  const auto result = nlohmann::json::parse(read_file(dir / "bench.json"));
  const train::RunConfig tiny = train::load_config(tiny_config(), {}).config;
  ASSERT_EQ(tiny.eval.batch_size, 32);
  EXPECT_EQ(result["test_items"], 70);
  EXPECT_EQ(result["scored_per_repeat"], 64);  // whole batches of 32, as T2M's loader drops the last
  EXPECT_EQ(result["repeats"], 2);
  EXPECT_EQ(result["motions_generated"], 2 * (64 + std::min<int64_t>(tiny.eval.mm_samples, 64) * tiny.eval.mm_repeats));
  EXPECT_GT(result["protocol_s"].get<double>(), 0.0);
  EXPECT_DOUBLE_EQ(result["projected_20_repeats_s"].get<double>(), result["protocol_s"].get<double>() * 10.0);
  // Every repetition scores texts and motions: some of the time, never all of it.
  EXPECT_GT(result["evaluator_s"].get<double>(), 0.0);
  EXPECT_LT(result["evaluator_s"].get<double>(), result["protocol_s"].get<double>());
  EXPECT_NEAR(result["generation_s"].get<double>() + result["evaluator_s"].get<double>(), result["protocol_s"].get<double>(), 1e-9);
  EXPECT_NEAR(result["generation_over_bound"].get<double>(),
              result["generation_s"].get<double>() / result["compute_bound_s"].get<double>(), 1e-9);
  EXPECT_EQ(test::run_cli("bench eval --config " + tiny_config() + " --motions 8").exit_code, 2);  // < one batch
  const auto nowhere = test::run_cli("bench eval --config " + tiny_config() + " --motions 32 --profile " +
                                     (dir / "missing" / "profile.tsv").string());
  EXPECT_EQ(nowhere.exit_code, 2);
  EXPECT_NE(nowhere.output.find((dir / "missing").string()), std::string::npos) << nowhere.output;
}

// bench serve on the tiny config: a row per session count, each instruction counted, and
// the interrupts' cuts within one token of the frame on screen.
TEST_F(BenchCli, ServeCountsEverySessionsInstructionsAndTheInterrupts) {
  if (test::run_cli("bench serve --help").exit_code != 0) GTEST_SKIP() << "built without the studio (no serve)";
  auto bench = test::run_cli("bench serve --config " + tiny_config() + " --run-dir " + run.string() +
                             " --sessions 2,1 --seconds 1 --motion-seconds 2 --interrupts 3 --json " +
                             (dir / "bench.json").string());
  ASSERT_EQ(bench.exit_code, 0) << bench.output;
  expect_run_directory_untouched();
  const auto result = nlohmann::json::parse(read_file(dir / "bench.json"));
  ASSERT_EQ(result["by_sessions"].size(), 2u);
  EXPECT_EQ(result["by_sessions"][0]["sessions"], 1);  // in increasing order
  EXPECT_EQ(result["by_sessions"][0]["instructions"], 2);
  EXPECT_EQ(result["by_sessions"][1]["instructions"], 4);
  EXPECT_GT(result["by_sessions"][1]["latency_p50_s"].get<double>(), 0.0);
  const int64_t largest = result["max_realtime_sessions"];
  EXPECT_TRUE(largest == 0 || largest == 1 || largest == 2);
  EXPECT_EQ(result["interrupts"]["count"], 3);
  EXPECT_GE(result["interrupts"]["due_p50_s"].get<double>(), 0.0);
  EXPECT_LE(result["interrupts"]["due_p95_s"].get<double>(), 0.2 + 1e-9);  // one token at 20 fps
  EXPECT_GT(result["interrupts"]["latency_p50_s"].get<double>(), 0.0);
  EXPECT_EQ(result["weights"], "random");
  EXPECT_TRUE(result["interrupts"]["joins"].is_null());  // random weights: the jerk of noise is not scored
  EXPECT_EQ(test::run_cli("bench serve --config " + tiny_config() + " --sessions 0").exit_code, 2);
}

// Double-round tokenizer training changes its head and tail lengths every step. Before the
// binary let jemalloc split its kept pages for smaller requests, each step mapped fresh
// ones: 60 steps peaked at 337 MB and 600 at 1,133 MB; now both at 288 (docs/training.md,
// "Memory").
TEST_F(BenchCli, DoubleRoundTrainingHoldsItsMemory) {
  const fs::path data = dir / "data";
  ASSERT_EQ(test::run_cli("synth --out " + data.string() + " --clips 64 --sequences 0 --seed 5").exit_code, 0);
  const auto peak_mb = [&](int steps) {
    const fs::path json = dir / ("train_" + std::to_string(steps) + ".json");
    auto bench = test::run_cli("bench train --stage tokenizer --config " + tiny_config() + " --run-dir " +
                               run.string() + " --set data.root=" + data.string() +
                               " --set threads=1 --set train.tokenizer.double_round=true --warmup 0 --steps " +
                               std::to_string(steps) + " --json " + json.string());
    EXPECT_EQ(bench.exit_code, 0) << bench.output;
    return nlohmann::json::parse(read_file(json))["peak_resident_mb"].get<double>();
  };
  const double short_run = peak_mb(60), long_run = peak_mb(600);
  EXPECT_LT(long_run - short_run, 200.0) << "60 steps peaked at " << short_run << " MB, 600 at " << long_run;
}

}  // namespace
}  // namespace ms
