// The text-to-motion protocol as T2M and MoMask run it (T2M's Text2MotionDatasetEval
// with a DataLoader of shuffle=True, drop_last=True, batch 32; MoMask's
// eval_t2m.evaluation_mask_transformer_test). Every repetition draws its own
// evaluation set: the test items shuffled and cut into batches of eval.batch_size with
// the incomplete last batch dropped, each item with a random caption and a random crop
// (draw_evaluation_set). For that set: a generated motion per item, at the crop's
// length (generate_motions); FID of the generated against the same repetition's real crops (as MoMask);
// R-precision top 1-3 and MM-Dist per batch; Diversity; MultiModality on
// eval.mm_samples items drawn at random, eval.mm_repeats generations each. The real
// crops are scored the same way as a reference row, their FID against an independent
// second draw of the split (T2M's ground-truth row). Repeated eval.repeats times,
// mean ± 1.96·σ/√R.
#pragma once
#include <map>
#include <random>
#include <string>
#include <vector>

#include "eval/evaluator.h"
#include "eval/metrics.h"
#include "src/pipeline/text_to_motion.h"

namespace ms::eval {

struct ProtocolReport {
  std::map<std::string, MeanCi> generated, real;
  int64_t repeats = 0, samples = 0;
};

// Each repetition's metrics, collected, then summarised as mean ± 1.96·σ/√R per metric.
struct RepeatedMetrics {
  std::map<std::string, std::vector<double>> generated, real;
  void add(const std::map<std::string, double>& generated_run, const std::map<std::string, double>& real_run);
  ProtocolReport report(int64_t samples) const;  // repeats: the runs added
};

// The crop of one item, as Text2MotionDatasetEval.__getitem__ draws it: the length cut
// down to a multiple of `unit`, one unit shorter with probability 1/3 (its coin of
// 'single', 'single', 'double'; never below one unit), starting anywhere in the clip.
struct Crop {
  int64_t start = 0, length = 0;
};
Crop draw_crop(int64_t frames, int64_t unit, std::mt19937_64& rng);

// One repetition's evaluation set over items with `frames[i]` frames and
// `caption_counts[i]` captions: a random permutation, the first ⌊n/batch⌋·batch
// items kept in that order (so consecutive runs of `batch` are the loader's
// batches), then each kept item's caption (uniform) and crop. Drawn in that order
// from `rng`. DataError when fewer than `batch` items.
struct EvaluationSet {
  std::vector<size_t> items, captions;
  std::vector<Crop> crops;
};
EvaluationSet draw_evaluation_set(const std::vector<int64_t>& frames, const std::vector<int64_t>& caption_counts,
                                  int64_t batch, int64_t unit, std::mt19937_64& rng);

// One repetition's matching metrics from row-aligned embeddings (row i: the text and
// motion of the i-th item): <prefix>r_precision_top1..3 and <prefix>mm_dist over
// consecutive batches of `batch` rows (a last batch too small to rank a top 3 is left
// out; the text-to-motion sets are whole batches), <prefix>diversity over `pairs` random
// pairs (fewer when there are fewer rows). With `captions`, repeated captions are ranked
// once per batch (see r_precision).
std::map<std::string, double> matching_scores(const Eigen::MatrixXd& text, const Eigen::MatrixXd& motion, int batch,
                                              int pairs, uint64_t seed,
                                              const std::vector<std::string>* captions = nullptr,
                                              const std::string& prefix = "");

// A motion for each of `captions`, of `tokens[i]` tokens, returned in the captions' order.
// They are generated longest first, in batches of `batch` neighbours in that order: a
// batch's transformer passes cost its longest motion's tokens in every row, and the
// protocol's own batches mix lengths (HumanML3D's 40 to 196 frames), so about a third of
// their products would go to padding. A motion's draw does not depend on its batch mates:
// the order changes which random numbers each motion gets, not how it is distributed.
std::vector<motion::FeatureMatrix> generate_motions(pipeline::TextToMotion& generator, const std::vector<std::string>& captions,
                                                    const std::vector<int64_t>& tokens, int64_t batch);

ProtocolReport evaluate_text_to_motion(const EvaluationOptions& options, pipeline::TextToMotion& generator,
                                       TextMotionEvaluator& evaluator, const data::MotionDataset& dataset,
                                       const std::vector<data::TrainingItem>& items);

// `{"generated": {metric: {"mean", "ci95"}}, "real": {...}, "repeats", "samples"}` and a
// Markdown table, written to <dir>/<name>.json and <dir>/<name>.md; returns the table.
std::string write_report(const ProtocolReport& report, const std::filesystem::path& dir, const std::string& name);

}  // namespace ms::eval
