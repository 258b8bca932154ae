// motionstream bench stream: streaming latency of a paper-size model (random weights) on
// this machine, against the compute bound (src/bench/stream_benchmark.h).
#include "src/bench/stream_benchmark.h"
#include "src/cli/bench_output.h"
#include "src/cli/command_context.h"
#include "src/util/compute_settings.h"
#include "src/util/files.h"

namespace ms::cli {
namespace {

int run_with(const train::ResolvedConfig& resolved, const cxxopts::ParseResult& args) {
  train::RunConfig c = resolved.config;
  const c10::Device device = resolve_device(c.device);
  const int64_t blas_threads = args.count("blas-threads") ? args["blas-threads"].as<int64_t>() : c.threads;
  configure_process(c, device, blas_threads);
  const std::string off = apply_kernels_off(c.kernels, args);
  bench::StreamBenchmarkOptions options;
  options.instructions = args["instructions"].as<int64_t>();
  options.seconds = args["seconds"].as<double>();
  options.profile = args["profile"].as<std::string>();
  nlohmann::json report = bench::benchmark_stream(c, device, options);
  report["config"] = resolved.source;
  report["blas_threads"] = blas_threads;
  report["kernels_off"] = off;
  print_and_save_json(report, args);
  return 0;
}

int run_bench_stream(int argc, char** argv) {
  cxxopts::Options options(argv[0],
                           "Streaming latency with paper-size models (random weights; --config picks the sizes, "
                           "default configs/humanml3d/paper.yaml with a CLIP-sized small text encoder).");
  add_config_options(options);
  options.add_options()("instructions", "Instructions streamed", cxxopts::value<int64_t>()->default_value("50"))(
      "seconds", "Motion per instruction", cxxopts::value<double>()->default_value("3"))(
      "blas-threads", "OpenBLAS threads (default: the config's threads; OpenBLAS's OpenMP build follows threads)", cxxopts::value<int64_t>())(
      "json", "Also write the result as JSON to this file", cxxopts::value<std::string>())(
      "profile", "Also write LibTorch's operator profile of the timed instructions to this file",
      cxxopts::value<std::string>()->default_value(""));
  add_kernels_off_option(options);
  auto args = parse_or_throw(options, argc, argv);
  // A benchmark never writes into a run directory of the user's: its text artifacts (a
  // vocabulary of its prompts) go to a scratch directory, removed afterwards.
  const ScratchDirectory scratch("motionstream_bench_stream");
  const std::string scratch_run = "run_dir=" + scratch.path().string();
  return run_with(load_benchmark_config(args, scratch_run), args);
}

const CommandRegistration registration("bench stream", "Streaming latency vs the compute bound (paper-size, random weights)",
                                       run_bench_stream);

}  // namespace
}  // namespace ms::cli
