// Linear warm-up then step decay, per optimiser step (MoMask's schedule):
//   lr(s) = lr * min(1, s / warmup_steps) * gamma^(number of milestones m with m < s)
// for the 1-based step s, so milestone m is the last step at the undecayed rate.
#pragma once
#include <torch/torch.h>

#include <cstdint>
#include <vector>

namespace ms::train {

class WarmupStepDecay {
 public:
  WarmupStepDecay(double peak_lr, int64_t warmup_steps, std::vector<int64_t> milestones, double gamma);

  double lr_at(int64_t step) const;

  // Stateful use by the trainer: advance() returns the rate of the next step.
  double advance() { return lr_at(++steps_taken_); }
  int64_t steps_taken() const { return steps_taken_; }

  // The state is the step count; the checkpoint also records the rate last used, so a
  // run resumed with a different schedule is visible in the log rather than silent.
  void save(torch::serialize::OutputArchive& archive) const;
  void load(torch::serialize::InputArchive& archive);

 private:
  double peak_lr_;
  int64_t warmup_steps_;
  std::vector<int64_t> milestones_;
  double gamma_;
  int64_t steps_taken_ = 0;
};

}  // namespace ms::train
