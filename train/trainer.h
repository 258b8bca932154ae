// The training loop every stage shares (Flashlight-style): train() starts a run in an
// empty run directory, resume() continues the newest checkpoint there, step for step as
// if the run had never stopped. Per step: sampler -> Stage::train_step -> backward ->
// gradient synchronisation -> clipping -> AdamW with warm-up/step-decay rate.
// Rank 0 alone writes RUN_DIR/metrics.jsonl and RUN_DIR/checkpoints/.
#pragma once
#include <torch/torch.h>

#include <cstdint>
#include <filesystem>
#include <memory>
#include <optional>

#include "src/runtime/checkpoint.h"
#include "train/collective.h"
#include "train/lr_schedule.h"
#include "train/metrics_log.h"
#include "train/trainer_options.h"
#include "train/sampler.h"
#include "train/stage.h"

namespace ms::train {

class InterruptGuard;

// Micro-batch `index` of `count` equal, contiguous slices of a step's global batch.
std::vector<int64_t> micro_batch_items(const std::vector<int64_t>& global, int64_t index, int64_t count);

enum class TrainStatus {
  kCompleted,    // reached TrainerOptions::steps
  kInterrupted,  // SIGINT/SIGTERM: checkpointed after the step in progress; resume() continues
};

struct TrainResult {
  TrainStatus status = TrainStatus::kCompleted;
  int64_t step = 0;                   // optimiser steps completed
  std::filesystem::path checkpoint;   // newest step checkpoint written or resumed from
  std::optional<double> best_score;   // best validation selection metric so far
};

class Trainer {
 public:
  // Moves the stage's modules to options.device and builds the optimiser over their
  // trainable parameters. Throws UsageError for invalid options.
  Trainer(Stage& stage, TrainerOptions options, std::filesystem::path run_dir,
          std::shared_ptr<Collective> collective = single_process());

  // Fresh run. UsageError when the run directory already holds step checkpoints.
  TrainResult train();
  // Continues from the newest step checkpoint; with none, starts fresh (so a requeued
  // job can always pass --resume). DataError for an unreadable, damaged (checksum) or
  // foreign checkpoint; with `fall_back` such a checkpoint is renamed *.pt.damaged and
  // the one before it is tried.
  TrainResult resume(bool fall_back = false);

  std::filesystem::path metrics_path() const { return run_dir_ / "metrics.jsonl"; }
  const runtime::CheckpointDirectory& checkpoints() const { return checkpoints_; }

  // Restores everything a checkpoint holds (also used to inspect or fork a run).
  void load_checkpoint(const std::filesystem::path& path);
  void save_checkpoint(const std::filesystem::path& path) const;

 private:
  struct StepOutcome {
    double loss;       // mean over all micro-batches of all ranks
    double lr;
    double grad_norm;
    int64_t frames;    // over all ranks
    bool stop;         // some rank was asked to stop (SIGINT/SIGTERM)
  };

  TrainResult run();
  // load_checkpoint's second half: an archive already read from `path`.
  void restore_checkpoint(torch::serialize::InputArchive& archive, const std::filesystem::path& path);
  // The ranks agree within the step on whether any was signalled (read after the
  // micro-batches, so a signal stops training after the step in progress).
  StepOutcome take_step(const InterruptGuard& interrupt, WindowMeans& window);
  // The one place ranks agree on gradients: sums the gradients of the micro-batches'
  // shares of the step's loss, and the step's totals, over the ranks.
  void synchronize_gradients(std::vector<double>& totals);
  int64_t parameter_count() const;  // trainable
  // The window's means over all ranks (every rank calls it at the same steps).
  std::map<std::string, double> mean_over_ranks(std::map<std::string, double> means) const;
  void validate(MetricsLog* log, ProgressReporter& progress);
  void save_step_checkpoint(ProgressReporter& progress);
  void set_train_mode(bool on);
  void check_finite_parameters() const;

  Stage& stage_;
  std::shared_ptr<Collective> collective_;  // before options_: their check needs the world size
  TrainerOptions options_;
  std::filesystem::path run_dir_;
  NamedModules modules_;
  std::vector<torch::Tensor> parameters_;  // trainable, each once
  std::unique_ptr<torch::optim::AdamW> optimizer_;
  WarmupStepDecay schedule_;
  EpochSampler sampler_;
  runtime::CheckpointDirectory checkpoints_;
  int64_t step_ = 0;
  std::optional<double> best_score_;
  std::filesystem::path last_checkpoint_;
};

}  // namespace ms::train
