// Models built from a run's model options: the one mapping from them to each model
// family's Options, completed with the sizes that follow from other models (the tokenizer's
// codebooks, the text encoder's widths, the longest token sequence). Training,
// generation, streaming, evaluation and benchmarks all build their models here.
#pragma once
#include <c10/core/Device.h>

#include <cstdint>
#include <memory>
#include <string>
#include <vector>

#include "src/runtime/run_model_options.h"

namespace ms::text {
class TextEncoder;
}

namespace ms::runtime {

// Tokens of the longest motion: max_frames / the tokenizer's frames per token.
int64_t max_target_tokens(const RunModelOptions& models);

model::MaskTransformerOptions mask_options(const RunModelOptions& models, const text::TextEncoder& text);
model::ResidualTransformerOptions residual_options(const RunModelOptions& models, const text::TextEncoder& text);
model::LengthEstimatorOptions length_options(const RunModelOptions& models, const text::TextEncoder& text);

// The run's text encoder (artifacts in RUN_DIR/text), on `device`. `training_captions`
// build the word vocabulary the first time (see text::TextEncoder::create).
std::shared_ptr<text::TextEncoder> create_text_encoder(const RunModelOptions& models,
                                                       const std::vector<std::string>& training_captions,
                                                       const c10::Device& device);

}  // namespace ms::runtime
