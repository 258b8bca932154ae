// The configuration of a whole run: every component's Options, gathered into the sections
// of a config file. Each component declares its own keys, defaults, ranges and help
// beside its fields (declare() in its *_options.h); this file adds the run's own keys
// (where it is, the device, precision, threads, seed) and the relations between sections.
// Training reads the whole of it; generation, streaming and evaluation get only the
// Options built here for them (run_models, text_to_motion_options, evaluation_options).
//
// Read with load_config: the embedded configs/tiny.yaml without --config, else the
// file and its base chain, then --set overrides (src/config/loader.h).
#pragma once
#include <cstdint>
#include <filesystem>
#include <string>
#include <vector>

#include "eval/evaluator_options.h"
#include "src/data/data_options.h"
#include "src/kernels/kernel_options.h"
#include "src/model/nn/precision_options.h"
#include "src/model/transformer/generation_options.h"
#include "src/model/transformer/transformer_options.h"
#include "src/model/vq/tokenizer_options.h"
#include "src/pipeline/text_to_motion_options.h"
#include "src/runtime/run_model_options.h"
#include "src/text/text_encoder_options.h"
#include "train/trainer_options.h"

namespace ms::train {

// The tokenizer's architecture and which trained weights the later stages use.
struct TokenizerSection : model::TokenizerOptions {
  std::string checkpoint;  // "" = RUN_DIR/tokenizer's best
};

// How runs report, besides metrics.jsonl.
struct LogOptions {
  bool tensorboard = TrainerOptions().tensorboard;
};

struct TrainingSection {
  TokenizerTrainingOptions tokenizer;
  TransformerTrainingOptions mask{150}, residual{200};
  LengthTrainingOptions length;
  EvaluatorTrainingOptions evaluator;
};

struct RunConfig {
  std::string run_dir = "runs/humanml3d";
  std::string device = "auto";  // auto | cpu | cuda[:N]
  model::Precision precision = model::Precision::kFloat32;
  kernels::Kernels kernels = kernels::Kernels::kAuto;
  int64_t threads = 1;
  int64_t seed = 1234;
  data::DataOptions data;
  TokenizerSection tokenizer;
  text::TextEncoderOptions text;
  model::MaskTransformerOptions mask;
  model::ResidualTransformerOptions residual;
  model::LengthEstimatorOptions length;
  model::GenerationOptions generate;
  eval::TextMotionEvaluatorOptions evaluator;
  eval::ProtocolOptions eval;
  TrainingSection train;
  DistributedOptions distributed;
  LogOptions log;
};

struct ResolvedConfig {
  RunConfig config;
  std::string yaml;    // the fully resolved config, with help comments
  std::string source;  // the file it came from ("configs/tiny.yaml (embedded)" by default)
};

// Loads `file` (empty: the embedded tiny config) with its base chain, then applies
// `overrides` ("key=value"). Throws UsageError naming file:line and key on any problem.
ResolvedConfig load_config(const std::filesystem::path& file, const std::vector<std::string>& overrides);

// The values `file` and `overrides` resolve to, one `key=value` per line, the paths they
// name not checked (they may be made later): what a sweep's stamp records, so that a run
// made under other defaults is not taken for this one.
std::string resolved_assignments(const std::filesystem::path& file, const std::vector<std::string>& overrides);

// A listing of every key with type, default and help.
std::string describe_config_keys();

// What inference and evaluation are given of a run's config.
runtime::RunModelOptions run_models(const RunConfig& config);
pipeline::TextToMotionOptions text_to_motion_options(const RunConfig& config);
eval::EvaluationOptions evaluation_options(const RunConfig& config);
// The evaluator scoring this run: eval.evaluator, else RUN_DIR/evaluator.
std::filesystem::path evaluator_location(const RunConfig& config);

}  // namespace ms::train
