// A trained run directory, read back: where each stage's checkpoint is
// (RUN_DIR/<stage>/checkpoints: best.pt, else the newest), and the trained models and
// normalisation loaded from it, in eval mode. Generation, streaming and evaluation read
// runs only through here; a missing stage is a UsageError naming the command that trains it.
#pragma once
#include <torch/torch.h>

#include <filesystem>
#include <memory>
#include <string>

#include "src/data/normalization.h"
#include "src/runtime/run_model_options.h"
#include "src/model/vq/tokenizer.h"
#include "src/text/text_encoder.h"

namespace ms::runtime {

// tokenizer_checkpoint, else the best (or newest) checkpoint of RUN_DIR/tokenizer, on
// `device`, in eval mode. `path` receives the file.
model::Tokenizer load_trained_tokenizer(const RunModelOptions& models, const c10::Device& device,
                                        std::filesystem::path* path = nullptr);

// The text encoder a transformer stage conditions on: its own trained copy (text.trainable;
// its weights come with the stage, see load_trained_stage) or the run's frozen encoder,
// created once and shared through `frozen`.
std::shared_ptr<text::TextEncoder> stage_text_encoder(const RunModelOptions& models,
                                                      std::shared_ptr<text::TextEncoder>& frozen,
                                                      const c10::Device& device);

// RUN_DIR/<stage>'s trained weights into `module` (and into `text` when it is trained with
// the stage), both moved to `device` in eval mode.
void load_trained_stage(const RunModelOptions& models, const std::string& stage,
                        const std::shared_ptr<torch::nn::Module>& module, text::TextEncoder& text,
                        const c10::Device& device);

// RUN_DIR/tokens/{mean,std}.npy: the statistics the run's tokens were made with.
std::filesystem::path run_statistics_dir(const RunModelOptions& models);
data::Normalizer load_run_normalizer(const RunModelOptions& models);

}  // namespace ms::runtime
