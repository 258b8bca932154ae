#include "src/bench/training_benchmark.h"

#include <fstream>
#include <numeric>
#include <vector>

#include "src/bench/measures.h"
#include "src/bench/operator_profile.h"
#include "src/model/nn/precision.h"
#include "src/runtime/compute_throughput.h"
#include "src/util/error.h"
#include "src/util/files.h"
#include "src/util/flop_counter.h"
#include "train/collective.h"
#include "train/trainer.h"

namespace ms::bench {
namespace {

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

}  // namespace

nlohmann::json benchmark_training(train::Stage& stage, train::TrainerOptions o, const TrainingBenchmarkOptions& options) {
  if (options.steps < 1 || options.warmup < 0) throw UsageError("--steps must be at least 1 and --warmup at least 0");
  o.steps = options.warmup + options.steps;
  o.log_every = 1;
  o.validate_every = 0;
  o.checkpoint_every = o.steps;
  o.keep_checkpoints = 1;
  o.tensorboard = false;
  const ScratchDirectory scratch("ms_bench_train");
  train::Trainer trainer(stage, o, scratch.path());
  OperatorProfile profile(options.profile);
  trainer.train();
  profile.write("step", static_cast<double>(o.steps));
  // The bound: the step's products at the throughput of one large product in the run's
  // precision, measured now on the run's device and threads.
  const double flop_per_step = step_flops(stage, o);
  const double gflops = runtime::matmul_gflops(4096, 1024, 1024, o.precision, o.device, runtime::Products::kTraining);
  const double bound_s = flop_per_step / (gflops * 1e9);

  // Per-step lines of the timed steps: seconds = 1 / steps_per_s, frames = frames_per_s · seconds.
  std::vector<double> seconds;
  double frames = 0;
  std::ifstream log(trainer.metrics_path());
  for (std::string text; std::getline(log, text);) {
    const auto line = nlohmann::json::parse(text);
    if (line["split"] != "train" || line["step"].get<int64_t>() <= options.warmup) continue;
    seconds.push_back(1.0 / line["steps_per_s"].get<double>());
    frames += line["frames_per_s"].get<double>() * seconds.back();
  }
  const double total = std::accumulate(seconds.begin(), seconds.end(), 0.0), p50 = percentile(seconds, 0.5);
  return {{"device", o.device.str()},
          {"precision", model::precision_name(o.precision)},
          {"thread_environment", thread_environment()},
          {"batch_size", o.batch_size},
          {"steps", options.steps},
          {"seconds_per_step", total / static_cast<double>(seconds.size())},
          {"seconds_per_step_p50", p50},
          {"frames_per_s", frames / total},
          {"gflop_per_step", flop_per_step / 1e9},
          {"matmul_gflops_per_s", gflops},
          {"compute_bound_s", bound_s},
          {"p50_over_bound", p50 / bound_s},
          {"peak_resident_mb", peak_resident_mb()}};
}

}  // namespace ms::bench
