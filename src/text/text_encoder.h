// The one text-encoder interface every stage uses, chosen by `text.encoder`:
//   clip  — OpenAI's ViT-B/32 text tower, frozen, CLIP's BPE tokenizer;
//   small — the same architecture at config sizes, over CLIP's BPE when `text.merges`
//           is given, else over a word vocabulary of the training captions; trained
//           jointly with each transformer (`text.trainable`) or frozen.
// A frozen encoder's features can be served from a TextFeatureCache (feature_cache.h).
//
// Artifacts live in RUN_DIR/text/: vocabulary.json (word vocabulary) and, for a frozen
// small encoder, frozen_encoder.pt, so that every stage and every later generation
// sees the same encoder.
#pragma once
#include <torch/torch.h>

#include <filesystem>
#include <memory>
#include <optional>
#include <string>
#include <vector>

#include "src/text/text_encoder_options.h"
#include "src/text/clip_tokenizer.h"
#include "src/text/text_transformer.h"
#include "src/text/word_vocabulary.h"

namespace ms::text {

class TextFeatureCache;

class TextEncoder {
 public:
  // `artifacts`: RUN_DIR/text. `training_captions` build the word vocabulary the first
  // time (ignored when it exists or BPE is used). Problems with the config are
  // UsageErrors naming the key; with the files, DataErrors naming the file.
  static std::shared_ptr<TextEncoder> create(const TextEncoderOptions& options, const std::filesystem::path& artifacts,
                                             const std::vector<std::string>& training_captions);

  // Features of a batch, on the model's device. Padded states are zero, so a caption's
  // features do not depend on the batch it is in. Served from the cache when one is
  // attached and holds every caption; gradients flow only when trainable().
  TextFeatures encode(const std::vector<std::string>& captions);
  // The ids the model reads for one caption: [start, ..., end], at most context_length.
  std::vector<int64_t> token_ids(const std::string& caption) const;

  // Uses (or builds, for `captions`) RUN_DIR/text/features.h5. Frozen encoders only.
  void attach_cache(const std::filesystem::path& path, const std::vector<std::string>& captions);

  bool trainable() const { return trainable_; }
  // Names the tokenizer, the sizes and a hash of every weight: a changed encoder has a
  // different identity, which invalidates caches built with the old one.
  std::string identity() const;
  int64_t width() const { return model->options.width(); }
  int64_t pooled_dim() const { return model->options.embed_dim(); }
  int64_t end_token() const;

  TextTransformer model{nullptr};

 private:
  TextEncoder() = default;
  TextFeatures run_model(const std::vector<std::string>& captions);

  std::optional<ClipTokenizer> bpe_;
  std::optional<WordVocabulary> words_;
  std::string tokenizer_identity_;
  int64_t context_length_ = 0;
  bool trainable_ = false;
  std::shared_ptr<TextFeatureCache> cache_;
};

}  // namespace ms::text
