// motionstream train tokenizer|mask|residual|length: every stage through the same
// trainer, run directory RUN_DIR/<stage>, resolved config written beside it.
#include <chrono>
#include <functional>
#include <iostream>
#include <memory>

#include "src/cli/command_context.h"
#include "src/util/error.h"
#include "train/distributed.h"
#include "train/evaluator_stage.h"
#include "train/tokenizer_stage.h"
#include "train/trainer.h"
#include "train/transformer_stages.h"

namespace ms::cli {
namespace {

using MakeStage = std::function<std::unique_ptr<train::Stage>(const config::Config&, const c10::Device&)>;
using StageSettings = std::function<const train::TrainerOptions&(const config::Config&)>;

int run_training(int argc, char** argv, const std::string& stage_name, const std::string& description,
                 const MakeStage& make_stage, const StageSettings& settings) {
  cxxopts::Options options(argv[0], description);
  add_config_options(options);
  options.add_options()("resume", "Continue from the newest checkpoint in the run directory");
  auto args = parse_or_throw(options, argc, argv);
  const CommandContext context(args);
  const config::Config& c = context.config();
  const train::Rendezvous where = train::rendezvous_from_environment();
  const auto collective = train::make_collective(where, std::chrono::seconds(c.distributed.timeout));
  // Several processes on CUDA without a device index in the config: one GPU per process
  // of a node, as torchrun and srun place them.
  const bool one_gpu_each = where.world_size > 1 && (c.device == "auto" || c.device == "cuda");
  const c10::Device device = one_gpu_each && context.device().is_cuda()
                                 ? c10::Device(c10::kCUDA, static_cast<c10::DeviceIndex>(where.local_rank))
                                 : context.device();
  const std::filesystem::path run_dir = std::filesystem::path(c.run_dir) / stage_name;
  std::unique_ptr<train::Stage> stage = make_stage(c, device);
  train::TrainerOptions trainer_options = settings(c);
  trainer_options.seed = c.seed;
  trainer_options.device = device;
  trainer_options.tensorboard = c.log.tensorboard;
  train::Trainer trainer(*stage, trainer_options, run_dir, collective);
  if (collective->is_main()) config::write_resolved(context.resolved(), run_dir);
  const train::TrainResult result = args.count("resume") ? trainer.resume() : trainer.train();
  if (!collective->is_main()) return 0;
  std::cout << (result.status == train::TrainStatus::kInterrupted ? "interrupted" : "finished") << " at step "
            << result.step << "; checkpoint " << result.checkpoint.string() << "\n";
  return 0;
}

template <typename StageType>
CommandRegistration training_command(const std::string& stage_name, const std::string& summary,
                                     const std::string& description, StageSettings settings) {
  return CommandRegistration("train " + stage_name, summary, [=](int argc, char** argv) {
    return run_training(
        argc, argv, stage_name, description,
        [](const config::Config& c, const c10::Device& d) { return std::make_unique<StageType>(c, d); }, settings);
  });
}

const CommandRegistration tokenizer = training_command<train::TokenizerStage>(
    "tokenizer", "Train the causal RVQ-VAE tokenizer",
    "Train the causal RVQ-VAE motion tokenizer (train.tokenizer, tokenizer.*).",
    [](const config::Config& c) -> const train::TrainerOptions& { return c.train.tokenizer; });
const CommandRegistration mask = training_command<train::MaskStage>(
    "mask", "Train the mask transformer (base RVQ layer)",
    "Train the mask transformer on the trained tokenizer's tokens (train.mask, mask.*, text.*).",
    [](const config::Config& c) -> const train::TrainerOptions& { return c.train.mask; });
const CommandRegistration residual = training_command<train::ResidualStage>(
    "residual", "Train the residual transformer (RVQ layers 1..Q-1)",
    "Train the residual transformer on the trained tokenizer's tokens (train.residual, residual.*, text.*).",
    [](const config::Config& c) -> const train::TrainerOptions& { return c.train.residual; });
const CommandRegistration length = training_command<train::LengthStage>(
    "length", "Train the length estimator (text -> token count)",
    "Train the length estimator: pooled text feature -> number of motion tokens (train.length, length.*).",
    [](const config::Config& c) -> const train::TrainerOptions& { return c.train.length; });

const CommandRegistration evaluator = training_command<train::EvaluatorStage>(
    "evaluator", "Train the text-motion matching evaluator",
    "Train the T2M text-motion matching evaluator contrastively on this dataset (train.evaluator, evaluator.*).",
    [](const config::Config& c) -> const train::TrainerOptions& { return c.train.evaluator; });

}  // namespace
}  // namespace ms::cli
