#include "train/trainer_options.h"

#include <string>

#include "src/util/error.h"

namespace ms::train {

namespace {
void require(bool ok, const std::string& field, const std::string& rule) {
  if (!ok) throw UsageError("trainer option " + field + " " + rule);
}
}  // namespace

void TrainerOptions::validate(int64_t world_size) const {
  require(steps >= 1, "steps", "must be >= 1");
  require(batch_size >= 1, "batch_size", "must be >= 1");
  require(accumulation >= 1, "accumulation", "must be >= 1");
  require(batch_size % (world_size * accumulation) == 0, "batch_size",
          "(" + std::to_string(batch_size) + ") must be a multiple of ranks x accumulation (" +
              std::to_string(world_size) + " x " + std::to_string(accumulation) + ")");
  require(lr > 0, "lr", "must be > 0");
  require(warmup_steps >= 0, "warmup_steps", "must be >= 0");
  for (size_t i = 0; i < lr_milestones.size(); ++i) {
    require(lr_milestones[i] >= 1, "lr_milestones", "entries must be >= 1");
    require(i == 0 || lr_milestones[i] > lr_milestones[i - 1], "lr_milestones", "must be strictly increasing");
  }
  require(lr_gamma > 0, "lr_gamma", "must be > 0");
  require(weight_decay >= 0, "weight_decay", "must be >= 0");
  require(betas[0] >= 0 && betas[0] < 1 && betas[1] >= 0 && betas[1] < 1, "betas", "must lie in [0, 1)");
  require(grad_clip >= 0, "grad_clip", "must be >= 0 (0 disables clipping)");
  require(checkpoint_every >= 1, "checkpoint_every", "must be >= 1");
  require(keep_checkpoints >= 1, "keep_checkpoints", "must be >= 1");
  require(validate_every >= 0, "validate_every", "must be >= 0 (0 disables validation)");
  require(log_every >= 1, "log_every", "must be >= 1");
}

}  // namespace ms::train
