// Settings of one training run, shared by every stage. The config layer maps its keys
// onto these fields; validate() rejects impossible values before any work starts.
#pragma once
#include <c10/core/Device.h>

#include <array>
#include <cstdint>
#include <vector>

namespace ms::train {

struct TrainerOptions {
  int64_t steps = 1000;       // optimiser steps in the whole run (a resumed run included)
  int64_t batch_size = 32;    // items drawn from the sampler per step (per rank)
  double lr = 2e-4;           // peak learning rate, reached at the end of warm-up
  int64_t warmup_steps = 0;   // linear ramp: step s (1-based) uses lr * s / warmup_steps
  std::vector<int64_t> lr_milestones;  // steps after milestone m use lr * gamma^(#milestones < step)
  double lr_gamma = 0.1;
  double weight_decay = 0.0;  // AdamW's decoupled decay, applied to every parameter
  std::array<double, 2> betas{0.9, 0.99};
  double grad_clip = 0.0;     // max global L2 norm of the gradients; 0 disables clipping
  int64_t checkpoint_every = 1000;  // the last step and interruptions always checkpoint too
  int64_t keep_checkpoints = 3;     // newest step checkpoints kept; best.pt is kept besides
  int64_t validate_every = 0;       // 0: never (the last step validates when > 0)
  int64_t log_every = 50;           // metrics.jsonl line and plain progress line period
  // Seeds the sampler's shuffles. The caller seeds LibTorch (seed_everything) before it
  // builds the stage, so initialisation and dropout follow from the same config.
  int64_t seed = 0;
  c10::Device device{c10::kCPU};    // modules are moved here; stages put batches here

  // UsageError naming the first field out of range.
  void validate() const;
};

}  // namespace ms::train
