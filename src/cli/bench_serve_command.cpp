// motionstream bench serve: how many sessions `serve` keeps in real time on this machine
// (paper-size models, random weights; or with --trained the run's own models, whose
// joins --interrupts then also scores for smoothness; src/bench/serve_benchmark.h).
#include <fmt/format.h>

#include <sstream>

#include "src/bench/serve_benchmark.h"
#include "src/cli/bench_output.h"
#include "src/cli/command_context.h"
#include "src/util/compute_settings.h"
#include "src/util/error.h"
#include "src/util/files.h"

namespace ms::cli {
namespace {

std::vector<int64_t> parse_counts(const std::string& text) {
  std::vector<int64_t> counts;
  std::istringstream items(text);
  for (std::string item; std::getline(items, item, ',');) {
    try {
      size_t used = 0;
      counts.push_back(std::stoll(item, &used));
      if (used != item.size()) throw std::invalid_argument(item);
    } catch (const std::exception&) {
      throw UsageError("--sessions " + text + ": expected counts such as 1,4,16");
    }
  }
  return counts;
}

int run_bench_serve(int argc, char** argv) {
  cxxopts::Options options(argv[0],
                           "Sessions one `serve` keeps in real time: its engine in-process with paper-size models "
                           "(random weights; --config picks the sizes; --trained: the run's own models), N sessions "
                           "each sent an instruction whenever its motion has --lead seconds left.");
  add_config_options(options);
  const bench::ServeBenchmarkOptions defaults;
  options.add_options()("sessions", "Session counts N, each measured on its own",
                        cxxopts::value<std::string>()->default_value("1,2,4,8,16"))(
      "seconds", "Motion per instruction", cxxopts::value<double>()->default_value(fmt::format("{}", defaults.seconds)))(
      "motion-seconds", "Motion per session for each N",
      cxxopts::value<double>()->default_value(fmt::format("{}", defaults.motion_seconds)))(
      "lead", "serve's --lead", cxxopts::value<double>()->default_value(fmt::format("{}", defaults.lead_seconds)))(
      "interrupts",
      "Then this many interrupts of one session's playing motion (0: none); with --trained also the Peak Jerk and "
      "AUJ of their joins beside as many ordinary joins",
      cxxopts::value<int64_t>()->default_value("0"))(
      "trained", "Measure the run's trained models (RUN_DIR, read only) instead of random weights")(
      "json", "Also write the result as JSON to this file", cxxopts::value<std::string>());
  auto args = parse_or_throw(options, argc, argv);
  bench::ServeBenchmarkOptions measure;
  measure.sessions = parse_counts(args["sessions"].as<std::string>());
  measure.seconds = args["seconds"].as<double>();
  measure.motion_seconds = args["motion-seconds"].as<double>();
  measure.lead_seconds = args["lead"].as<double>();
  measure.interrupts = args["interrupts"].as<int64_t>();
  if (measure.interrupts < 0) throw UsageError("--interrupts must be at least 0");
  measure.trained = args.count("trained") > 0;
  const ScratchDirectory scratch("motionstream_bench_serve_run");
  const train::ResolvedConfig resolved =
      measure.trained ? load_config(args) : load_benchmark_config(args, "run_dir=" + scratch.path().string());
  train::RunConfig c = resolved.config;
  const c10::Device device = resolve_device(c.device);
  configure_process(c, device, c.threads);
  nlohmann::json report = bench::benchmark_serve(c, device, measure);
  report["config"] = resolved.source;
  print_and_save_json(report, args);
  return 0;
}

const CommandRegistration registration("bench serve", "Sessions kept in real time by one serve (paper-size, random weights)",
                                       run_bench_serve);

}  // namespace
}  // namespace ms::cli
