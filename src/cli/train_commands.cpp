// motionstream train tokenizer|mask|residual|length|evaluator: every stage through the
// same trainer, run directory RUN_DIR/<stage>, resolved config written beside it; and
// `bench train`, the same steps timed.

#include <algorithm>
#include <chrono>
#include <functional>
#include <iostream>
#include <memory>
#include <nlohmann/json.hpp>

#include "src/bench/training_benchmark.h"
#include "src/cli/bench_output.h"
#include "src/config/loader.h"
#include "src/cli/command_context.h"
#include "src/util/error.h"
#include "train/distributed.h"
#include "train/evaluator_stage.h"
#include "train/tokenizer_stage.h"
#include "train/trainer.h"
#include "train/transformer_stages.h"

namespace ms::cli {
namespace {

using MakeStage = std::function<std::unique_ptr<train::Stage>(const train::RunConfig&, const c10::Device&)>;
using StageSettings = std::function<const train::TrainerOptions&(const train::RunConfig&)>;

// A stage's trainer options with the settings the config holds outside train.<stage>.
train::TrainerOptions trainer_options(const StageSettings& settings, const train::RunConfig& c, const c10::Device& device) {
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
  const train::RunConfig& c = context.config();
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
  if (collective->is_main()) config::write_resolved(context.resolved().yaml, run_dir);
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
  return [](const train::RunConfig& c, const c10::Device& d) { return std::make_unique<StageType>(c, d); };
}

const std::vector<StageEntry>& stages() {
  static const std::vector<StageEntry> all = {
      {"tokenizer", "Train the causal RVQ-VAE tokenizer",
       "Train the causal RVQ-VAE motion tokenizer (train.tokenizer, tokenizer.*).", make<train::TokenizerStage>(),
       [](const train::RunConfig& c) -> const train::TrainerOptions& { return c.train.tokenizer; }},
      {"mask", "Train the mask transformer (base RVQ layer)",
       "Train the mask transformer on the trained tokenizer's tokens (train.mask, mask.*, text.*).",
       make<train::MaskStage>(), [](const train::RunConfig& c) -> const train::TrainerOptions& { return c.train.mask; }},
      {"residual", "Train the residual transformer (RVQ layers 1..Q-1)",
       "Train the residual transformer on the trained tokenizer's tokens (train.residual, residual.*, text.*).",
       make<train::ResidualStage>(),
       [](const train::RunConfig& c) -> const train::TrainerOptions& { return c.train.residual; }},
      {"length", "Train the length estimator (text -> token count)",
       "Train the length estimator: pooled text feature -> number of motion tokens (train.length, length.*).",
       make<train::LengthStage>(), [](const train::RunConfig& c) -> const train::TrainerOptions& { return c.train.length; }},
      {"evaluator", "Train the text-motion matching evaluator",
       "Train the T2M text-motion matching evaluator contrastively on this dataset (train.evaluator, evaluator.*).",
       make<train::EvaluatorStage>(),
       [](const train::RunConfig& c) -> const train::TrainerOptions& { return c.train.evaluator; }},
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

// `bench train --stage S`: the stage's own training steps through the trainer, in a
// scratch run directory (src/bench/training_benchmark.h).
int run_bench_train(int argc, char** argv) {
  cxxopts::Options options(argv[0], "Training step time of one stage with the config's model and data.");
  add_config_options(options);
  options.add_options()("stage", "tokenizer, mask, residual, length or evaluator", cxxopts::value<std::string>())(
      "steps", "Timed steps", cxxopts::value<int64_t>()->default_value("5"))(
      "warmup", "Steps before the timed ones", cxxopts::value<int64_t>()->default_value("2"))(
      "json", "Also write the result as JSON to this file", cxxopts::value<std::string>())(
      "profile", "Also write LibTorch's operator profile of every step (warm-up included) to this file",
      cxxopts::value<std::string>()->default_value(""));
  add_kernels_off_option(options);
  auto args = parse_or_throw(options, argc, argv);
  if (!args.count("stage")) throw UsageError("--stage is required: tokenizer, mask, residual, length or evaluator");
  const std::string name = args["stage"].as<std::string>();
  const auto entry = std::find_if(stages().begin(), stages().end(), [&](const StageEntry& e) { return e.name == name; });
  if (entry == stages().end())
    throw UsageError("--stage '" + name + "': expected tokenizer, mask, residual, length or evaluator");
  bench::TrainingBenchmarkOptions benchmark;
  benchmark.steps = args["steps"].as<int64_t>();
  benchmark.warmup = args["warmup"].as<int64_t>();
  benchmark.profile = args["profile"].as<std::string>();
  const CommandContext context(args);
  const train::RunConfig& c = context.config();
  const std::string off = apply_kernels_off(c.kernels, args);
  std::unique_ptr<train::Stage> stage = entry->make(c, context.device());
  nlohmann::json report =
      bench::benchmark_training(*stage, trainer_options(entry->settings, c, context.device()), benchmark);
  report["stage"] = name;
  report["config"] = context.resolved().source;
  report["threads"] = c.threads;
  report["kernels_off"] = off;
  print_and_save_json(report, args);
  return 0;
}

const CommandRegistration bench_train("bench train", "Training step time of one stage (s/step, frames/s, memory)",
                                      run_bench_train);

}  // namespace
}  // namespace ms::cli
