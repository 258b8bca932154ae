// The typed configuration of every motionstream run: the Options structs of every layer,
// gathered. A default is written once, as the initial value of its field in the layer's
// *_options.h header (or below, for the few options that belong to no lower layer);
// config.cpp's declare() binds each field to its key with help and range. Only those
// options headers are included (no LibTorch beyond torch/arg.h and c10's Device).
//
// Layers, later wins: built-in defaults (the paper's HumanML3D values) < the config
// file (which may name a `base:` file, resolved relative to itself) < `--set
// section.key=value` overrides. Without --config the embedded configs/tiny.yaml is used.
#pragma once
#include <cstdint>
#include <filesystem>
#include <string>
#include <vector>

#include "eval/evaluator_options.h"
#include "src/data/data_options.h"
#include "src/model/transformer/generation_options.h"
#include "src/kernels/kernel_options.h"
#include "src/model/nn/precision_options.h"
#include "src/model/vq/tokenizer_options.h"
#include "src/model/transformer/transformer_options.h"
#include "src/text/text_encoder_options.h"
#include "train/trainer_options.h"

namespace ms::config {

// Sections whose options are not a lower layer's: where the data is, and which trained
// tokenizer the later stages use.
struct Data : data::DataOptions {
  std::string root = "data/HumanML3D";  // a HumanML3D-layout folder or a packed .h5 file
  std::string sequences;                // composition sequences: folder with <split>.json + features/
  double feat_bias = 5.0;               // Std divisor of the root and foot-contact dims (MoMask's RVQ-VAE: 5)
};

struct Tokenizer : model::TokenizerOptions {
  std::string checkpoint;  // trained weights later stages use ("" = RUN_DIR/tokenizer's best)
};

// How runs report, besides metrics.jsonl.
struct Log {
  bool tensorboard = train::TrainerOptions().tensorboard;
};

// Data-parallel jobs of several processes (train/distributed.h).
struct Distributed {
  int64_t timeout = 600;  // seconds
  std::string backend = "auto";
};

struct Train {
  train::TokenizerTrainingOptions tokenizer;
  train::TransformerTrainingOptions mask{150}, residual{200};
  train::LengthTrainingOptions length;
  train::EvaluatorTrainingOptions evaluator;
};

struct Config {
  std::string run_dir = "runs/humanml3d";
  std::string device = "auto";  // auto | cpu | cuda[:N]
  model::Precision precision = model::Precision::kFloat32;
  kernels::Kernels kernels = kernels::Kernels::kAuto;
  int64_t threads = 1;
  int64_t seed = 1234;
  Data data;
  Tokenizer tokenizer;
  text::TextEncoderOptions text;
  model::MaskTransformerOptions mask;
  model::ResidualTransformerOptions residual;
  model::LengthEstimatorOptions length;
  model::GenerationOptions generate;
  eval::TextMotionEvaluatorOptions evaluator;
  eval::ProtocolOptions eval;
  Train train;
  Distributed distributed;
  Log log;
};

struct Resolved {
  Config config;
  std::string yaml;    // the fully resolved config, with help comments
  std::string source;  // the file it came from ("configs/tiny.yaml (embedded)" by default)
};

// Loads `file` (empty: the embedded tiny config) with its base chain, then applies
// `overrides` ("key=value"). Throws UsageError naming file:line and key on any problem.
Resolved load(const std::filesystem::path& file, const std::vector<std::string>& overrides);

// The built-in defaults alone, and a listing of every key with type, default and help.
Config defaults();
std::string describe_keys();

// The value of one key of a resolved config, as YAML text (for scripts).
std::string get_value(const Resolved& resolved, const std::string& key);

// Writes RUN_DIR/config.yaml (atomically), as every run does.
void write_resolved(const Resolved& resolved, const std::filesystem::path& run_dir);

// The embedded configs/tiny.yaml text (generated at build time).
const char* embedded_tiny_yaml();

}  // namespace ms::config
