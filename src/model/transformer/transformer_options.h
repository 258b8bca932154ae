// Options of the conditioned transformers (paper §3.2-3.3) and the length estimator. Each
// default is written here once, as the field's initial value (the paper's configuration);
// declare() gives each configurable field its key. Sizes that follow from another
// model (the tokenizer's codebooks, the text encoder's widths, the longest token
// sequence) are set by src/runtime/model_factory.h and are not configured.
#pragma once
#include <torch/arg.h>

#include <cstdint>
#include <string>
#include <utility>
#include <vector>

#include "src/util/option_declarations.h"

namespace ms::model {

enum class ConditionMode { kCrossAttention, kInContext, kAdaLnZero };
// The names configs use.
inline const std::vector<std::pair<std::string, ConditionMode>> kConditionModes = {
    {"cross_attention", ConditionMode::kCrossAttention},
    {"in_context", ConditionMode::kInContext},
    {"adaln_zero", ConditionMode::kAdaLnZero}};

struct TransformerOptions {
  TORCH_ARG(int64_t, width) = 384;
  TORCH_ARG(int64_t, layers) = 6;
  TORCH_ARG(int64_t, heads) = 6;
  TORCH_ARG(int64_t, ffn_width) = 1024;
  TORCH_ARG(double, dropout) = 0.2;  // MoMask's (the paper gives none)
  TORCH_ARG(ConditionMode, condition) = ConditionMode::kCrossAttention;
  TORCH_ARG(int64_t, compression) = 2;        // R: tokens merged per position (the paper: 1, 2 or 4)
  TORCH_ARG(int64_t, max_tokens) = 64;        // memory + target tokens, before compression
  TORCH_ARG(int64_t, text_width) = 512;       // the text encoder's token states
  TORCH_ARG(int64_t, text_pooled_dim) = 512;  // the text encoder's pooled feature

 public:
  // The keys of the `name` transformer (mask, residual) in its section, with its
  // classifier-free guidance drop (a field of the Mask/ResidualTransformerOptions).
  void declare(const OptionDeclarations& d, const std::string& name, double* condition_drop) {
    d.add("width", &width_, "Model width d of the " + name + " transformer.", {{8}, {}});
    d.add("layers", &layers_, "Transformer blocks.", {{1}, {}});
    d.add("heads", &heads_, "Attention heads (must divide the width).", {{1}, {}});
    d.add("ffn_width", &ffn_width_, "Hidden width of each block's feed-forward layer.", {{1}, {}});
    d.add("dropout", &dropout_, "Dropout in attention, feed-forward and embeddings.", {{0.0}, {1.0}});
    d.add_choice("condition", &condition_, kConditionModes,
                 "Text injection: cross_attention, in_context (pooled text as a token) or adaln_zero.");
    d.add("compression", &compression_, "Token compression R: tokens merged per position (the paper: 1, 2 or 4).",
          {{1}, {8}});
    d.add("condition_drop", condition_drop, "Probability of training without the text (classifier-free guidance).",
          {{0.0}, {1.0}});
  }
};

struct MaskTransformerOptions {
  TORCH_ARG(int64_t, codebook_size) = 0;  // the tokenizer's
  TORCH_ARG(TransformerOptions, backbone);
  // Classifier-free guidance: probability of a training sample without its text.
  TORCH_ARG(double, condition_drop) = 0.1;

 public:
  int64_t mask_id() const { return codebook_size_; }
  int64_t pad_id() const { return codebook_size_ + 1; }
  void declare(const OptionDeclarations& d) {
    backbone_.declare(d, "mask", &condition_drop_);
  }
};

struct ResidualTransformerOptions {
  TORCH_ARG(int64_t, codebook_size) = 0;   // the tokenizer's
  TORCH_ARG(int64_t, num_quantizers) = 0;  // the tokenizer's
  // The paper describes token compression for the mask transformer (§3.2) and none for the
  // residual one, and MoMask's has none: off here.
  TORCH_ARG(TransformerOptions, backbone) = TransformerOptions().compression(1);
  TORCH_ARG(double, condition_drop) = 0.2;

 public:
  void declare(const OptionDeclarations& d) {
    backbone_.declare(d, "residual", &condition_drop_);
  }
};

// MoMask's LengthEstimator: hidden → hidden/2 → hidden/4 → max_tokens + 1 classes.
struct LengthEstimatorOptions {
  TORCH_ARG(int64_t, text_dim) = 512;   // the text encoder's pooled feature
  TORCH_ARG(int64_t, hidden) = 512;
  TORCH_ARG(int64_t, max_tokens) = 49;  // the longest motion, in tokens
  TORCH_ARG(double, dropout) = 0.2;

 public:
  void declare(const OptionDeclarations& d) {
    d.add("hidden", &hidden_, "Width of the length estimator's first layer (then /2, /4).", {{4}, {}});
  }
};

}  // namespace ms::model
