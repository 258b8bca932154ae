// The contract between the trainer and a trainable stage (tokenizer, mask transformer,
// residual transformer, length estimator, evaluator). The stage owns its modules and its
// data; the trainer owns the loop, the optimiser, the schedule, the data order,
// checkpoints and logs. A stage never calls backward() or steps an optimiser.
#pragma once
#include <torch/torch.h>

#include <cstdint>
#include <map>
#include <memory>
#include <optional>
#include <string>
#include <utility>
#include <vector>

#include "src/runtime/checkpoint.h"

namespace ms::train {

class Collective;

using runtime::NamedModules;

// What the trainer hands the stage for one micro-batch. A step's global batch is cut into
// equal micro-batches, `accumulation` per rank, and the step minimises the mean of their
// losses (as DistributedDataParallel does); the default generators are seeded from
// (seed, step, micro_batch) before each, so every random draw of a micro-batch is the
// same whichever rank computes it, and 2 ranks reach the parameters of 1 rank that
// accumulates 2 micro-batches.
struct Batch {
  std::vector<int64_t> items;  // dataset indices in [0, Stage::num_train_items())
  int64_t step = 0;            // the step being taken, 1-based
  int64_t epoch = 0;           // sampler epoch of the step's first item
  int64_t micro_batch = 0;     // index in [0, micro_batches) over all ranks
  int64_t micro_batches = 1;
  // The same for every micro-batch of the step: for draws the whole step shares.
  uint64_t step_seed = 0;
  Collective* collective = nullptr;  // for agreeing with the other ranks during the forward pass
};

struct StepResult {
  torch::Tensor loss;  // scalar; the trainer calls backward() on it
  // Named detached scalars. Loss terms and metrics are logged alike (means over the log
  // window); they are kept apart so that a non-finite loss can be blamed on its term.
  std::map<std::string, torch::Tensor> loss_terms;
  std::map<std::string, torch::Tensor> metrics;  // e.g. per-layer perplexity
  int64_t frames = 0;  // motion frames processed, for frames/s
};

struct Validation {
  std::map<std::string, double> metrics;
  std::string selection_metric;  // the key of `metrics` that decides best.pt
  bool higher_is_better = false;
};

class Stage {
 public:
  virtual ~Stage() = default;
  // Everything optimised and checkpointed. Parameters are optimised; buffers (EMA
  // codebooks, running statistics) are checkpointed with them.
  virtual NamedModules modules() = 0;
  // Size of the training set the sampler shuffles.
  virtual int64_t num_train_items() const = 0;
  // Forward pass and loss for one micro-batch, with modules in train mode.
  virtual StepResult train_step(const Batch& batch) = 0;
  // After the step's micro-batches, once their gradients are summed over the ranks and
  // before the optimiser steps: updates from batch statistics (EMA codebooks), reduced
  // through Batch::collective so that every rank's buffers stay identical.
  virtual void finish_step() {}
  // Called every TrainerOptions::validate_every steps, on every rank, in eval mode under
  // NoGradGuard; training never depends on its random draws (each micro-batch reseeds).
  // nullopt: the stage has no validation.
  virtual std::optional<Validation> validate(int64_t /*step*/) { return std::nullopt; }
  // Stage state that is not a module tensor (e.g. a private std::mt19937).
  virtual void save_extra_state(torch::serialize::OutputArchive& /*archive*/) const {}
  virtual void load_extra_state(torch::serialize::InputArchive& /*archive*/) {}
};

}  // namespace ms::train
