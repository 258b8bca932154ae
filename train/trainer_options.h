// Settings of one training run. Each default is written here once, as the field's
// initial value; declare() gives every field but `betas`, `device`, `precision`, `seed` and
// `tensorboard` (the run sets those from the keys device, precision, seed and
// log.tensorboard) its `train.<stage>.*` key.
#pragma once
#include <c10/core/Device.h>

#include <array>
#include <cstdint>
#include <string>
#include <vector>

#include "src/model/nn/precision_options.h"
#include "src/util/option_declarations.h"

namespace ms::train {

struct TrainerOptions {
  int64_t steps = 100000;     // optimiser steps in the whole run (a resumed run included)
  int64_t batch_size = 64;    // items drawn from the sampler per step (summed over all ranks)
  int64_t accumulation = 1;   // micro-batches per rank and step (gradient accumulation)
  double lr = 2e-4;           // peak learning rate, reached at the end of warm-up
  int64_t warmup_steps = 2000;  // linear ramp: step s (1-based) uses lr * s / warmup_steps
  std::vector<int64_t> lr_milestones;  // steps after milestone m use lr * gamma^(#milestones < step)
  double lr_gamma = 0.1;
  double weight_decay = 0.0;  // AdamW's decoupled decay, applied to every parameter
  std::array<double, 2> betas{0.9, 0.99};
  double grad_clip = 1.0;     // max global L2 norm of the gradients; 0 disables clipping
  int64_t checkpoint_every = 1000;  // the last step and interruptions always checkpoint too
  int64_t keep_checkpoints = 3;     // newest step checkpoints kept; best.pt is kept besides
  int64_t validate_every = 5000;    // 0: never (the last step validates when > 0)
  int64_t log_every = 50;           // metrics.jsonl line and plain progress line period
  bool tensorboard = false;         // also TensorBoard event files in RUN_DIR/tensorboard
  // Seeds the sampler's shuffles and every micro-batch's random draws. The caller seeds
  // LibTorch (seed_everything) before it builds the stage, so initialisation follows
  // from the same config.
  int64_t seed = 0;
  c10::Device device{c10::kCPU};    // modules are moved here; stages put batches here
  model::Precision precision = model::Precision::kFloat32;  // of the forward passes (model/nn/precision.h)

  // UsageError naming the first field out of range (a config has been checked already;
  // this guards options built in code, and the batch's split over `world_size` ranks).
  void validate(int64_t world_size = 1) const;
  // The keys of the `stage` stage, in its section train.<stage>.
  void declare(const OptionDeclarations& d, const std::string& stage) {
    d.add("steps", &steps, "Optimisation steps of the " + stage + " stage.", {{1}, {}});
    d.add("batch_size", &batch_size, "Samples per step (summed over all ranks).", {{1}, {}});
    d.add("accumulation", &accumulation,
          "Micro-batches per rank and step (gradient accumulation); ranks x accumulation must divide batch_size.",
          {{1}, {}});
    d.add("lr", &lr, "Peak learning rate (AdamW).", {{0.0}, {1.0}});
    d.add("checkpoint_every", &checkpoint_every, "Steps between checkpoints; the last step always saves.", {{1}, {}});
    d.add("warmup_steps", &warmup_steps, "Linear learning-rate warm-up steps.", {{0}, {}});
    d.add("lr_milestones", &lr_milestones,
          "Steps after which the learning rate is multiplied by lr_gamma (increasing).");
    d.add("lr_gamma", &lr_gamma, "Step-decay factor at each milestone.", {{0.0}, {1.0}});
    d.add("weight_decay", &weight_decay, "AdamW decoupled weight decay.", {{0.0}, {1.0}});
    d.add("grad_clip", &grad_clip, "Max global gradient L2 norm (0 = off).", {{0.0}, {}});
    d.add("keep_checkpoints", &keep_checkpoints, "Newest step checkpoints kept (best.pt is kept besides).",
          {{1}, {}});
    d.add("validate_every", &validate_every, "Steps between validations (0 = never).", {{0}, {}});
    d.add("log_every", &log_every, "Steps between metrics-log lines.", {{1}, {}});
  }
};

// The paper's schedules (§4.1.3: AdamW, lr 2e-4, batch 256), its epochs expressed as steps
// of HumanML3D's training split: 23,384 motions (train.txt) are 92 batches of 256. Where
// the paper is silent, MoMask's options/vq_option.py and options/train_option.py: a
// 2,000-step warm-up and MultiStepLR milestones (which fall after the paper's last step).
constexpr int64_t kHumanML3DTrainMotions = 23384;
constexpr int64_t steps_for_epochs(int64_t epochs, int64_t batch) {
  return epochs * ((kHumanML3DTrainMotions + batch - 1) / batch);
}

struct TokenizerTrainingOptions : TrainerOptions {
  TokenizerTrainingOptions() {
    batch_size = 256;
    steps = steps_for_epochs(1500, batch_size);  // 138,000
    lr_milestones = {150000, 250000};
  }
  int64_t window = 64;                // frames per training window
  bool double_round = true;           // paper §3.1 double-round training
  double position_loss_weight = 0.5;  // extra SmoothL1 weight on the root-relative positions

  void declare(const OptionDeclarations& d) {
    TrainerOptions::declare(d, "tokenizer");
    d.add("window", &window, "Frames per training window (a multiple of the frames per token).", {{8}, {}});
    d.add("double_round", &double_round,
          "Double-round training: the window's tail is encoded afresh while the decoder continues.");
    d.add("position_loss_weight", &position_loss_weight,
          "Extra SmoothL1 weight on the root-relative joint positions (dims 4..66).", {{0.0}, {}});
  }
};

struct TransformerTrainingOptions : TrainerOptions {
  explicit TransformerTrainingOptions(int64_t epochs) {  // mask 150, residual 200
    batch_size = 256;
    steps = steps_for_epochs(epochs, batch_size);
    lr_milestones = {50000};
    weight_decay = 1e-5;  // MoMask's transformer trainers
  }
  double memory_prob = 0.5;  // share of samples trained with memory tokens in front

  void declare(const OptionDeclarations& d, const std::string& stage) {
    TrainerOptions::declare(d, stage);
    d.add("memory_prob", &memory_prob,
          "Share of samples with memory tokens in front (context from earlier in the motion or the "
          "previous segment of a composition sequence).",
          {{0.0}, {1.0}});
  }
};

struct LengthTrainingOptions : TrainerOptions {
  // MoMask's TrainLenEstOptions: 300 epochs of batch 64 at lr 1e-4.
  LengthTrainingOptions() {
    lr = 1e-4;
    steps = steps_for_epochs(300, batch_size);  // 109,800
  }
};

struct EvaluatorTrainingOptions : TrainerOptions {
  EvaluatorTrainingOptions() { steps = 100000, batch_size = 32, lr = 1e-4; }
};

// Data-parallel jobs of several processes (train/distributed.h).
struct DistributedOptions {
  int64_t timeout = 600;  // seconds
  std::string backend = "auto";

  void declare(const OptionDeclarations& d) {
    d.add("timeout", &timeout,
          "Seconds a rank waits in a collective for the others (rank 0 writing a checkpoint included) "
          "before the run stops with an error naming the ranks behind.",
          {{1}, {}});
    d.add("backend", &backend,
          "c10d's process group: nccl reduces on the GPUs (CUDA devices, a LibTorch built with NCCL), gloo "
          "on the CPU (any device), auto nccl where it can.",
          {{}, {}, {}, "auto|gloo|nccl", "auto, gloo or nccl"});
  }
};

}  // namespace ms::train
