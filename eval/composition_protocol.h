// The composition protocol as FlowMDM evaluates it (runners/eval.py,
// data_loaders/datasets_composition.py, utils/metrics.py; the paper's Table 1 and its
// BABEL table). Compositions of (text, length) segments, from a FlowMDM evaluation file
// (eval.compositions) or drawn from the data with the run's seed, are each generated
// as ONE stream (src/stream); then
//  * subsequences: every generated segment against the real references (clips and
//    sub-clips of eval.reference_min_frames..max_frames; BABEL: frame-labelled
//    segments without "transition"): FID, R-precision in batches of eval.batch_size in
//    composition order with repeated captions ranked once per batch, MM-Dist, Diversity;
//  * transitions: the eval.transition_window frames centred on each join (none after
//    the last segment), recovered to joints on their own, against real crops of that
//    length (HumanML3D: one from each clip and sub-clip long enough; BABEL:
//    frames/window from each sequence): FID, Diversity, Peak Jerk, Area Under Jerk
//    (reference jerk eval.gt_jerk, or measured on the real crops);
// repeated eval.composition_repeats times, mean ± 1.96·σ/√R. Generated segments too
// short for the evaluator and windows that do not fit are left out and counted.
#pragma once
#include <filesystem>
#include <random>
#include <string>
#include <vector>

#include "eval/evaluator.h"
#include "eval/t2m_protocol.h"
#include "src/pipeline/text_to_motion.h"

namespace ms::eval {

// One entry of a FlowMDM evaluation file.
struct Composition {
  int64_t id = 0;
  std::vector<std::string> texts;
  std::vector<int64_t> lengths;  // frames, one per text
  std::string scenario;          // "" when the entry has none
};

// A JSON list of {"id": int, "text": [str], "lengths": [int], "scenario"?: str}; with a
// non-empty `scenario`, entries of another scenario are left out (entries without one
// are kept, as FlowMDM does). A malformed file is a DataError naming the file, the
// entry and the key.
std::vector<Composition> read_compositions(const std::filesystem::path& file, const std::string& scenario = "");
void write_compositions(const std::vector<Composition>& compositions, const std::filesystem::path& file);

// The real side: subsequence references with their captions, and transition crops.
struct CompositionReferences {
  std::vector<motion::FeatureMatrix> segments;
  std::vector<std::string> texts;
  std::vector<std::vector<std::string>> tokens;  // the evaluator's word/POS tokens of each text
  std::vector<motion::FeatureMatrix> transitions;
};

// The references of eval.composition_data for `split` (BABEL: data.sequences/<split>.json),
// drawn with `rng` (captions and crops). DataError when too few remain to evaluate.
CompositionReferences composition_references(const EvaluationOptions& options, const data::MotionDataset& dataset,
                                             const std::string& split, std::mt19937_64& rng);

// `count` compositions of `segments` segments, each a uniformly drawn reference's
// caption and length (what a FlowMDM evaluation file holds, for this data and seed).
std::vector<Composition> draw_compositions(const CompositionReferences& references, int64_t count, int64_t segments,
                                           std::mt19937_64& rng);

// The segments' cumulative starts and the windows' first frames for one composition
// of `lengths`: FlowMDM's slicing (segment i spans [Σ_{<i}, Σ_{≤i})) and windows
// [join − window/2, join − window/2 + window) at every join.
struct CompositionLayout {
  std::vector<int64_t> segment_starts, window_starts;
};
CompositionLayout composition_layout(const std::vector<int64_t>& lengths, int window);

ProtocolReport evaluate_composition(const EvaluationOptions& options, pipeline::TextToMotion& generator,
                                    TextMotionEvaluator& evaluator, const data::MotionDataset& dataset,
                                    const std::string& split);

}  // namespace ms::eval
