// The text-to-motion protocol (as T2M / MoMask run it): for every test item a
// random caption of it and its ground-truth length, a generated motion; the evaluator's
// embeddings of texts, generated and real motions; FID, R-precision top 1-3, MM-Dist,
// Diversity and MultiModality; all of it repeated `eval.repeats` times and reported as
// mean ± 1.96·σ/√R. Real motions are scored the same way as a reference row.
#pragma once
#include <map>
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

ProtocolReport evaluate_text_to_motion(const config::Config& config, pipeline::TextToMotion& generator,
                                       TextMotionEvaluator& evaluator, const data::MotionDataset& dataset,
                                       const std::vector<data::TrainingItem>& items);

// `{"generated": {metric: {"mean", "ci95"}}, "real": {...}, "repeats", "samples"}` and a
// Markdown table, written to <dir>/<name>.json and <dir>/<name>.md; returns the table.
std::string write_report(const ProtocolReport& report, const std::filesystem::path& dir, const std::string& name);

}  // namespace ms::eval
