// Options of the conditioned transformers (paper §3.2-3.3) and the length estimator. Each
// default is written here once, as the field's initial value (the paper's configuration);
// src/config binds each configurable field to its key. Sizes that follow from another
// model (the tokenizer's codebooks, the text encoder's widths, the longest token
// sequence) are set by src/runtime/model_factory.h and are not configured.
#pragma once
#include <torch/arg.h>

#include <cstdint>
#include <string>
#include <utility>
#include <vector>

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
};

struct MaskTransformerOptions {
  TORCH_ARG(int64_t, codebook_size) = 0;  // the tokenizer's
  TORCH_ARG(TransformerOptions, backbone);
  // Classifier-free guidance: probability of a training sample without its text.
  TORCH_ARG(double, condition_drop) = 0.1;

 public:
  int64_t mask_id() const { return codebook_size_; }
  int64_t pad_id() const { return codebook_size_ + 1; }
};

struct ResidualTransformerOptions {
  TORCH_ARG(int64_t, codebook_size) = 0;   // the tokenizer's
  TORCH_ARG(int64_t, num_quantizers) = 0;  // the tokenizer's
  // The paper describes token compression for the mask transformer (§3.2) and none for the
  // residual one, and MoMask's has none: off here.
  TORCH_ARG(TransformerOptions, backbone) = TransformerOptions().compression(1);
  TORCH_ARG(double, condition_drop) = 0.2;
};

// MoMask's LengthEstimator: hidden → hidden/2 → hidden/4 → max_tokens + 1 classes.
struct LengthEstimatorOptions {
  TORCH_ARG(int64_t, text_dim) = 512;   // the text encoder's pooled feature
  TORCH_ARG(int64_t, hidden) = 512;
  TORCH_ARG(int64_t, max_tokens) = 49;  // the longest motion, in tokens
  TORCH_ARG(double, dropout) = 0.2;
};

}  // namespace ms::model
