// What text-to-motion inference runs with: the run's models, the decoding settings, the
// precision of the forward passes and the frame rate of the motion.
#pragma once
#include "src/model/nn/precision_options.h"
#include "src/model/transformer/generation_options.h"
#include "src/runtime/run_model_options.h"

namespace ms::pipeline {

struct TextToMotionOptions {
  runtime::RunModelOptions models;
  model::GenerationOptions generate;  // its memory_tokens is models.memory_tokens
  model::Precision precision = model::Precision::kFloat32;
  double fps = 20.0;  // of the motion (data.fps)
};

}  // namespace ms::pipeline
