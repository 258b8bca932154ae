// `bench train`'s measurement: one stage's own training steps through the trainer (its
// data path, loss, optimiser), timed, against the step's compute bound (the floating-point
// work of its matrix products over the throughput of one large product).
#pragma once
#include <nlohmann/json.hpp>

#include <cstdint>
#include <string>

#include "train/stage.h"
#include "train/trainer_options.h"

namespace ms::bench {

struct TrainingBenchmarkOptions {
  int64_t steps = 5;    // timed
  int64_t warmup = 2;   // steps before the timed ones
  std::string profile;  // LibTorch's operator profile of every step (warm-up included); "" for none
};

// Trains `stage` for warmup + steps steps with `trainer`'s settings (logging every step,
// no validation, one checkpoint at the end, in a scratch run directory removed after),
// on the threads the caller set, and returns seconds per step (mean and p50), frames per
// second, the compute bound and the peak resident memory: the JSON `bench train` prints.
nlohmann::json benchmark_training(train::Stage& stage, train::TrainerOptions trainer,
                                  const TrainingBenchmarkOptions& options);

}  // namespace ms::bench
