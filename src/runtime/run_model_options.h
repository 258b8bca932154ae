// What a run's models are and where its trained ones are stored: the part of a run's
// config (train/run_config.h maps it) that building and loading the models needs.
// Generation, streaming and evaluation see this, not the training settings.
#pragma once
#include <cstdint>
#include <string>

#include "src/model/transformer/transformer_options.h"
#include "src/model/vq/tokenizer_options.h"
#include "src/text/text_encoder_options.h"

namespace ms::runtime {

struct RunModelOptions {
  std::string run_dir = "runs/humanml3d";  // RUN_DIR: text/, tokens/ and each stage's checkpoints/
  std::string tokenizer_checkpoint;        // "" = RUN_DIR/tokenizer's best
  model::TokenizerOptions tokenizer;
  text::TextEncoderOptions text;
  model::MaskTransformerOptions mask;
  model::ResidualTransformerOptions residual;
  model::LengthEstimatorOptions length;
  int64_t max_frames = 196;   // the longest motion (data.max_frames)
  int64_t memory_tokens = 8;  // the most memory tokens in front of a segment (generate.memory_tokens)
};

}  // namespace ms::runtime
