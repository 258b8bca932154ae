// motionstream train tokenizer|mask|residual|length|evaluator: every stage through the
// same trainer, run directory RUN_DIR/<stage>, resolved config written beside it; and
// `bench train`, the same steps timed.

#include <algorithm>
#include <chrono>
#include <fstream>
#include <functional>
#include <iostream>
#include <memory>
#include <nlohmann/json.hpp>
#include <numeric>

#include "src/bench/measures.h"
#include "src/bench/operator_profile.h"
#include "src/cli/bench_output.h"
#include "src/cli/command_context.h"
#include "src/model/precision.h"
#include "src/runtime/compute_throughput.h"
#include "src/util/error.h"
#include "src/util/files.h"
#include "src/util/flop_counter.h"
#include "train/distributed.h"
#include "train/evaluator_stage.h"
#include "train/tokenizer_stage.h"
#include "train/trainer.h"
#include "train/transformer_stages.h"

namespace ms::cli {
namespace {

using MakeStage = std::function<std::unique_ptr<train::Stage>(const config::Config&, const c10::Device&)>;
using StageSettings = std::function<const train::TrainerOptions&(const config::Config&)>;

// A stage's trainer options with the settings the config holds outside train.<stage>.
train::TrainerOptions trainer_options(const StageSettings& settings, const config::Config& c, const c10::Device& device) {
  train::TrainerOptions o = settings(c);
  o.seed = c.seed;
  o.device = device;
  o.precision = c.precision;
  o.tensorboard = c.log.tensorboard;
  return o;
}

int run_training(int argc, char** argv, const std::string& stage_name, const std::string& description,
                 const MakeStage& make_stage, const StageSettings& settings) {
  cxxopts::Options options(argv[0], description);
  add_config_options(options);
  options.add_options()("resume", "Continue from the newest checkpoint in the run directory")(
      "fallback", "With --resume: a damaged newest checkpoint is renamed *.damaged and the one before it used");
  auto args = parse_or_throw(options, argc, argv);
  const CommandContext context(args);
  const config::Config& c = context.config();
  const train::Rendezvous where = train::rendezvous_from_environment();
  // Several processes on CUDA without a device index in the config: one GPU per process
  // of a node, as torchrun and srun place them.
  const bool one_gpu_each = where.world_size > 1 && (c.device == "auto" || c.device == "cuda");
  const c10::Device device =
      one_gpu_each && context.device().is_cuda()
          ? c10::Device(c10::kCUDA, static_cast<c10::DeviceIndex>(
                                        train::gpu_of_local_rank(where.local_rank, torch::cuda::device_count())))
          : context.device();
  const auto collective =
      train::make_collective(where, std::chrono::seconds(c.distributed.timeout), c.distributed.backend, device);
  const std::filesystem::path run_dir = std::filesystem::path(c.run_dir) / stage_name;
  std::unique_ptr<train::Stage> stage = make_stage(c, device);
  train::Trainer trainer(*stage, trainer_options(settings, c, device), run_dir, collective);
  if (collective->is_main()) config::write_resolved(context.resolved(), run_dir);
  if (args.count("fallback") && !args.count("resume")) throw UsageError("--fallback goes with --resume");
  const train::TrainResult result = args.count("resume") ? trainer.resume(args.count("fallback") > 0) : trainer.train();
  if (!collective->is_main()) return 0;
  std::cout << (result.status == train::TrainStatus::kInterrupted ? "interrupted" : "finished") << " at step "
            << result.step << "; checkpoint " << result.checkpoint.string() << "\n";
  return 0;
}

// Every trainable stage: its command, its Stage and its trainer settings.
struct StageEntry {
  std::string name, summary, description;
  MakeStage make;
  StageSettings settings;
};

template <typename StageType>
MakeStage make() {
  return [](const config::Config& c, const c10::Device& d) { return std::make_unique<StageType>(c, d); };
}

const std::vector<StageEntry>& stages() {
  static const std::vector<StageEntry> all = {
      {"tokenizer", "Train the causal RVQ-VAE tokenizer",
       "Train the causal RVQ-VAE motion tokenizer (train.tokenizer, tokenizer.*).", make<train::TokenizerStage>(),
       [](const config::Config& c) -> const train::TrainerOptions& { return c.train.tokenizer; }},
      {"mask", "Train the mask transformer (base RVQ layer)",
       "Train the mask transformer on the trained tokenizer's tokens (train.mask, mask.*, text.*).",
       make<train::MaskStage>(), [](const config::Config& c) -> const train::TrainerOptions& { return c.train.mask; }},
      {"residual", "Train the residual transformer (RVQ layers 1..Q-1)",
       "Train the residual transformer on the trained tokenizer's tokens (train.residual, residual.*, text.*).",
       make<train::ResidualStage>(),
       [](const config::Config& c) -> const train::TrainerOptions& { return c.train.residual; }},
      {"length", "Train the length estimator (text -> token count)",
       "Train the length estimator: pooled text feature -> number of motion tokens (train.length, length.*).",
       make<train::LengthStage>(), [](const config::Config& c) -> const train::TrainerOptions& { return c.train.length; }},
      {"evaluator", "Train the text-motion matching evaluator",
       "Train the T2M text-motion matching evaluator contrastively on this dataset (train.evaluator, evaluator.*).",
       make<train::EvaluatorStage>(),
       [](const config::Config& c) -> const train::TrainerOptions& { return c.train.evaluator; }},
  };
  return all;
}

const std::vector<CommandRegistration> training_commands = [] {
  std::vector<CommandRegistration> registrations;
  for (const StageEntry& e : stages())
    registrations.emplace_back("train " + e.name, e.summary, [&e](int argc, char** argv) {
      return run_training(argc, argv, e.name, e.description, e.make, e.settings);
    });
  return registrations;
}();

// The matrix products of one training step of a whole batch (forward and backward),
// counted in a step of its own after the timed ones: counting hooks every operator and
// would slow them down.
double step_flops(train::Stage& stage, const train::TrainerOptions& o) {
  train::Batch batch;
  for (int64_t i = 0; i < o.batch_size; ++i) batch.items.push_back(i % stage.num_train_items());
  batch.step = o.steps + 1;
  const auto alone = train::single_process();
  batch.collective = alone.get();
  for (auto& named : stage.modules()) named.second->train();
  const FlopCounter counter;
  train::StepResult result = [&] {
    const model::PrecisionScope precision(o.precision, o.device);
    return stage.train_step(batch);
  }();
  result.loss.backward();
  return counter.flops();
}

// `bench train --stage S`: the stage's own training steps through the trainer (its data
// path, loss, optimiser and, for several processes, its collectives), in a scratch run
// directory; the first --warmup steps are not timed.
int run_bench_train(int argc, char** argv) {
  cxxopts::Options options(argv[0], "Training step time of one stage with the config's model and data.");
  add_config_options(options);
  options.add_options()("stage", "tokenizer, mask, residual, length or evaluator", cxxopts::value<std::string>())(
      "steps", "Timed steps", cxxopts::value<int64_t>()->default_value("5"))(
      "warmup", "Steps before the timed ones", cxxopts::value<int64_t>()->default_value("2"))(
      "json", "Also write the result as JSON to this file", cxxopts::value<std::string>())(
      "profile", "Also write LibTorch's operator profile of every step (warm-up included) to this file",
      cxxopts::value<std::string>()->default_value(""));
  auto args = parse_or_throw(options, argc, argv);
  if (!args.count("stage")) throw UsageError("--stage is required: tokenizer, mask, residual, length or evaluator");
  const std::string name = args["stage"].as<std::string>();
  const auto entry = std::find_if(stages().begin(), stages().end(), [&](const StageEntry& e) { return e.name == name; });
  if (entry == stages().end())
    throw UsageError("--stage '" + name + "': expected tokenizer, mask, residual, length or evaluator");
  const int64_t steps = args["steps"].as<int64_t>(), warmup = args["warmup"].as<int64_t>();
  if (steps < 1 || warmup < 0) throw UsageError("--steps must be at least 1 and --warmup at least 0");
  const CommandContext context(args);
  const config::Config& c = context.config();
  std::unique_ptr<train::Stage> stage = entry->make(c, context.device());
  train::TrainerOptions o = trainer_options(entry->settings, c, context.device());
  o.steps = warmup + steps;
  o.log_every = 1;
  o.validate_every = 0;
  o.checkpoint_every = o.steps;
  o.keep_checkpoints = 1;
  o.tensorboard = false;
  const ScratchDirectory scratch("ms_bench_train_" + name);
  train::Trainer trainer(*stage, o, scratch.path());
  bench::OperatorProfile profile(args["profile"].as<std::string>());
  trainer.train();
  profile.write("step", static_cast<double>(o.steps));
  // The bound: the step's products at the throughput of one large product in the run's
  // precision, measured now on the run's device and threads.
  const double flop_per_step = step_flops(*stage, o);
  const double gflops = runtime::matmul_gflops(4096, 1024, 1024, c.precision, context.device(),
                                                runtime::Products::kTraining);
  const double bound_s = flop_per_step / (gflops * 1e9);

  // Per-step lines of the timed steps: seconds = 1 / steps_per_s, frames = frames_per_s · seconds.
  std::vector<double> seconds;
  double frames = 0;
  std::ifstream log(trainer.metrics_path());
  for (std::string text; std::getline(log, text);) {
    const auto line = nlohmann::json::parse(text);
    if (line["split"] != "train" || line["step"].get<int64_t>() <= warmup) continue;
    seconds.push_back(1.0 / line["steps_per_s"].get<double>());
    frames += line["frames_per_s"].get<double>() * seconds.back();
  }
  const double total = std::accumulate(seconds.begin(), seconds.end(), 0.0);
  std::sort(seconds.begin(), seconds.end());
  nlohmann::json report = {{"stage", name},
                           {"config", context.resolved().source},
                           {"device", context.device().str()},
                           {"precision", model::precision_name(c.precision)},
                           {"threads", c.threads},
                           {"thread_environment", bench::thread_environment()},
                           {"batch_size", o.batch_size},
                           {"steps", steps},
                           {"seconds_per_step", total / static_cast<double>(seconds.size())},
                           {"seconds_per_step_p50", seconds[seconds.size() / 2]},
                           {"frames_per_s", frames / total},
                           {"gflop_per_step", flop_per_step / 1e9},
                           {"matmul_gflops_per_s", gflops},
                           {"compute_bound_s", bound_s},
                           {"p50_over_bound", seconds[seconds.size() / 2] / bound_s},
                           {"peak_resident_mb", bench::peak_resident_mb()}};
  print_and_save_json(report, args);
  return 0;
}

const CommandRegistration bench_train("bench train", "Training step time of one stage (s/step, frames/s, memory)",
                                      run_bench_train);

}  // namespace
}  // namespace ms::cli
