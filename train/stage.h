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

// What the trainer hands the stage for one optimiser step.
struct Batch {
  std::vector<int64_t> items;  // dataset indices in [0, Stage::num_train_items()), this rank's share
  int64_t step = 0;            // the step being taken, 1-based
  int64_t epoch = 0;           // sampler epoch of the first item
  Collective* collective = nullptr;  // for reducing batch statistics across ranks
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
  // Forward pass and loss for one batch, with modules in train mode.
  virtual StepResult train_step(const Batch& batch) = 0;
  // Called every TrainerOptions::validate_every steps, in eval mode under NoGradGuard; the
  // RNG streams are restored afterwards, so validating never changes training. nullopt:
  // the stage has no validation.
  virtual std::optional<Validation> validate(int64_t /*step*/) { return std::nullopt; }
  // Stage state that is not a module tensor (e.g. a private std::mt19937).
  virtual void save_extra_state(torch::serialize::OutputArchive& /*archive*/) const {}
  virtual void load_extra_state(torch::serialize::InputArchive& /*archive*/) {}
};

}  // namespace ms::train
