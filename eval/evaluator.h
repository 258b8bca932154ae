// The text-motion evaluator as a whole: the matching model, its word vocabulary (GloVe or
// learned) and its own feature normalisation, stored together in an evaluator run
// directory (RUN_DIR/evaluator: words.json, sizes.json, mean.npy, std.npy, checkpoints/).
// train/evaluator_stage.h trains one contrastively (`motionstream train evaluator`), so
// every dataset — the synthetic one included — gets its own evaluator.
#pragma once
#include <torch/torch.h>

#include <Eigen/Dense>
#include <filesystem>
#include <memory>
#include <string>
#include <vector>

#include "eval/evaluator_model.h"
#include "eval/word_vectorizer.h"
#include "eval/evaluator_options.h"
#include "src/data/dataset.h"
#include "src/data/normalization.h"

namespace ms::eval {

// T2M's unit_length: the movement encoder downsamples motions by 4 frames, so the
// evaluator sees lengths cut to a multiple of it (unrelated to the tokenizer's tokens).
constexpr int64_t kUnitLength = 4;

class TextMotionEvaluator {
 public:
  // A new evaluator for training on motions of at most `max_frames`: vocabulary from GloVe
  // (options.glove, frozen vectors) or from `train_tokens` (learned), statistics from
  // `statistics` with options.feat_bias. Writes its artifacts to `dir`.
  static TextMotionEvaluator create(const TextMotionEvaluatorOptions& options, int64_t max_frames,
                                    const data::FeatureStatistics& statistics,
                                    const std::vector<std::vector<std::string>>& train_tokens,
                                    const std::filesystem::path& dir);
  // The trained evaluator at `location` (an evaluator run directory or a checkpoint inside
  // one), scoring motions of at most `max_frames`. UsageError when there is none.
  static TextMotionEvaluator load(const std::filesystem::path& location, int64_t max_frames,
                                  const c10::Device& device);
  // An evaluator run directory `dir` from the official assets: finest.tar, the GloVe
  // subset folder and the evaluator's own mean/std (Comp_v6_KLD01/meta, i.e. MDM's
  // t2m_mean.npy / t2m_std.npy). Score with it through eval.evaluator=dir.
  static void import_official(const std::filesystem::path& finest, const std::filesystem::path& glove,
                              const std::filesystem::path& mean, const std::filesystem::path& std,
                              const std::filesystem::path& dir);

  // (N, 512) embeddings, computed in batches, in eval mode.
  Eigen::MatrixXd embed_texts(const std::vector<std::vector<std::string>>& tokens);
  // De-normalised features, each at least 4 frames (trimmed to a multiple of 4).
  Eigen::MatrixXd embed_motions(const std::vector<motion::FeatureMatrix>& motions);

  // Wall-clock seconds spent in embed_texts and embed_motions so far: a protocol's scoring.
  double embedding_seconds() const { return embedding_s_; }

  // Batch tensors for training, on the model's device.
  struct TextBatch {
    torch::Tensor word_ids, pos_ids, lengths;
  };
  TextBatch text_batch(const std::vector<std::vector<std::string>>& tokens) const;
  struct MotionBatch {
    torch::Tensor features, lengths;
  };
  MotionBatch motion_batch(const std::vector<motion::FeatureMatrix>& motions) const;

  Evaluator model{nullptr};

 private:
  TextMotionEvaluator(const EvaluatorOptions& options, std::vector<std::string> words, data::Normalizer normalizer,
                      int64_t max_frames);
  WordVectorizer vectorizer_;
  data::Normalizer normalizer_;
  int64_t padded_frames_ = 196;
  double embedding_s_ = 0;
};

// Row-major copy of a (N, d) tensor.
Eigen::MatrixXd to_embeddings(const torch::Tensor& tensor);

}  // namespace ms::eval
