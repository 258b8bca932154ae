#include "train/lr_schedule.h"

#include <spdlog/spdlog.h>

#include <algorithm>
#include <cmath>
#include <utility>

namespace ms::train {

WarmupStepDecay::WarmupStepDecay(double peak_lr, int64_t warmup_steps, std::vector<int64_t> milestones,
                                 double gamma)
    : peak_lr_(peak_lr), warmup_steps_(warmup_steps), milestones_(std::move(milestones)), gamma_(gamma) {}

double WarmupStepDecay::lr_at(int64_t step) const {
  const double warm = warmup_steps_ > 0 ? std::min(1.0, static_cast<double>(step) / warmup_steps_) : 1.0;
  const auto decays = std::count_if(milestones_.begin(), milestones_.end(), [&](int64_t m) { return m < step; });
  return peak_lr_ * warm * std::pow(gamma_, static_cast<double>(decays));
}

void WarmupStepDecay::save(torch::serialize::OutputArchive& archive) const {
  archive.write("steps_taken", c10::IValue(steps_taken_));
  archive.write("last_lr", c10::IValue(lr_at(steps_taken_)));
}

void WarmupStepDecay::load(torch::serialize::InputArchive& archive) {
  c10::IValue steps, last_lr;
  archive.read("steps_taken", steps);
  archive.read("last_lr", last_lr);
  steps_taken_ = steps.toInt();
  if (last_lr.toDouble() != lr_at(steps_taken_))
    spdlog::warn("learning-rate schedule changed since the checkpoint: step {} used lr {:g}, now {:g}",
                 steps_taken_, last_lr.toDouble(), lr_at(steps_taken_));
}

}  // namespace ms::train
