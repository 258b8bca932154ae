// motionstream bench eval: the whole text-to-motion protocol at HumanML3D's test size,
// timed (src/bench/eval_benchmark.h).
#include "src/bench/eval_benchmark.h"
#include "src/cli/bench_output.h"
#include "src/cli/command_context.h"
#include "src/util/compute_settings.h"
#include "src/util/error.h"
#include "src/util/files.h"

namespace ms::cli {
namespace {

int run_bench_eval(int argc, char** argv) {
  cxxopts::Options options(argv[0],
                           "Times the whole text-to-motion protocol (eval t2m, generation included) on a random "
                           "test split of HumanML3D's size with paper-size models at random weights (--config "
                           "picks the sizes, default configs/humanml3d/paper.yaml with a CLIP-sized small text "
                           "encoder).");
  add_config_options(options);
  options.add_options()("motions", "Test motions", cxxopts::value<int>()->default_value(std::to_string(bench::kHumanMl3dTestMotions)))(
      "repeats", "Repetitions (default: the config's eval.repeats); the report projects 20", cxxopts::value<int64_t>())(
      "json", "Also write the result as JSON to this file", cxxopts::value<std::string>())(
      "profile", "Also write LibTorch's operator profile of the protocol to this file",
      cxxopts::value<std::string>()->default_value(""));
  add_kernels_off_option(options);
  const auto args = parse_or_throw(options, argc, argv);
  // The random folder (about 0.5 GB at 4,384 motions) and the text artifacts go to a
  // scratch directory, removed afterwards.
  const ScratchDirectory scratch("motionstream_bench_eval");
  const train::ResolvedConfig resolved = load_benchmark_config(args, "run_dir=" + scratch.path().string());
  train::RunConfig c = resolved.config;
  const c10::Device device = resolve_device(c.device);
  configure_process(c, device, c.threads);
  const std::string off = apply_kernels_off(c.kernels, args);
  bench::EvalBenchmarkOptions eval_options;
  eval_options.motions = args["motions"].as<int>();
  if (args.count("repeats")) {
    eval_options.repeats = args["repeats"].as<int64_t>();
    if (eval_options.repeats < 1) throw UsageError("--repeats must be at least 1");
  }
  eval_options.profile = args["profile"].as<std::string>();
  nlohmann::json result = bench::benchmark_eval(c, device, eval_options, scratch.path());
  result["config"] = resolved.source;
  result["kernels_off"] = off;
  print_and_save_json(result, args);
  return 0;
}

const CommandRegistration registration("bench eval",
                                       "Whole text-to-motion protocol at HumanML3D's test size (paper-size, random weights)",
                                       run_bench_eval);

}  // namespace
}  // namespace ms::cli
