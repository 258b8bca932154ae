// The dataset as motion tokens, for the transformer stages: every training item of a
// split tokenised once by the trained tokenizer and cached in RUN_DIR/tokens/<split>.h5,
// keyed by the tokenizer checkpoint's content (a retrained tokenizer rebuilds it).
//
// Items:
//  * clips — each training item (data::training_items) at each of the 4 frame offsets
//    within a token (the field's random crops, made once), at most data.max_frames
//    frames; no context;
//  * sequence segments (when data.sequences is set) — each segment after the first of a
//    composition sequence, the whole sequence tokenised causally as one stream, with up
//    to generate.memory_tokens tokens of the previous segment in front as context.
//
// A batch (make_batch) draws one caption per item and, with probability memory_prob,
// memory tokens: the item's context if it has one, else the tokens before a random split
// of the same motion. Memory lengths are multiples of R; the sequence is laid out
// [memory][target][padding] with the padded length a multiple of R.
#pragma once
#include <torch/torch.h>

#include <filesystem>
#include <string>
#include <vector>

#include "train/run_config.h"
#include "src/model/transformer/token_layout.h"

namespace ms::train {

struct TokenItem {
  torch::Tensor codes;  // (Q, L) int64: context, then target
  int64_t context = 0;  // tokens of `codes` before the target (a previous segment)
  std::vector<std::string> captions;
};

struct TokenDataset {
  std::vector<TokenItem> items;
  std::string tokenizer_identity;
  int64_t num_quantizers = 0;

  std::vector<std::string> captions() const;  // every caption, with repeats
};

// Loads RUN_DIR/tokens/<split>.h5 if it was made by the same tokenizer checkpoint from the
// same data settings, else tokenises `split` and writes it.
TokenDataset load_token_dataset(const RunConfig& config, const std::string& split, const c10::Device& device);

struct TokenBatch {
  torch::Tensor codes;        // (B, Q, L), 0 at padding
  model::TokenLayout layout;  // memory lengths, target and padding positions
  std::vector<std::string> captions;
};

struct BatchOptions {
  double memory_prob = 0;
  int64_t memory_tokens = 0;  // most memory tokens, a multiple of compression
  int64_t compression = 1;
  int64_t max_target_tokens = 49;
};

// Random choices from LibTorch's default generator (so a resumed run repeats them).
TokenBatch make_batch(const TokenDataset& data, const std::vector<int64_t>& indices, const BatchOptions& options);

}  // namespace ms::train
