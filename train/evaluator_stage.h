// The evaluator's training stage (`motionstream train evaluator`).
#pragma once
#include <torch/torch.h>

#include <memory>
#include <optional>
#include <vector>

#include "eval/evaluator.h"
#include "train/run_config.h"
#include "src/data/dataset.h"
#include "train/stage.h"

namespace ms::train {

// Trains the text-motion evaluator contrastively, as T2M does: matching pairs pulled
// together, shifted negatives pushed beyond a margin; each motion cropped to a multiple
// of eval::kUnitLength frames (with probability 1/3 one unit less) at a random start.
// Validation: R-precision and MM-Dist on the val split.
class EvaluatorStage : public Stage {
 public:
  EvaluatorStage(const RunConfig& config, const c10::Device& device);
  NamedModules modules() override { return {{"evaluator", evaluator_->model.ptr()}}; }
  int64_t num_train_items() const override { return static_cast<int64_t>(train_items_.size()); }
  StepResult train_step(const Batch& batch) override;
  std::optional<Validation> validate(int64_t step) override;

 private:
  RunConfig config_;
  c10::Device device_;
  data::MotionDataset dataset_;
  std::vector<data::TrainingItem> train_items_, val_items_;
  std::unique_ptr<eval::TextMotionEvaluator> evaluator_;
};

}  // namespace ms::train
