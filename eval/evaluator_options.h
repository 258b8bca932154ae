// Options of the text-motion evaluator and of the evaluation protocols. Each default is
// written here once, as the field's initial value (the official T2M evaluator's sizes
// and protocol constants); declare() gives them their `evaluator.*` and `eval.*` keys.
#pragma once
#include <torch/arg.h>

#include <cstdint>
#include <string>
#include <utility>
#include <vector>

#include "src/data/data_options.h"
#include "src/util/option_declarations.h"

namespace ms::eval {

// The matching model's sizes (T2M's text_mot_match networks).
struct EvaluatorOptions {
  TORCH_ARG(int64_t, vocabulary) = 4199;  // words of the GloVe subset (set from the vocabulary used)
  TORCH_ARG(int64_t, word_dim) = 300;
  TORCH_ARG(int64_t, pos_classes) = 15;
  TORCH_ARG(int64_t, motion_dim) = 259;  // features without the 4 foot contacts
  TORCH_ARG(int64_t, movement_width) = 512;
  TORCH_ARG(int64_t, text_hidden) = 512;
  TORCH_ARG(int64_t, motion_hidden) = 1024;
  TORCH_ARG(int64_t, embedding_dim) = 512;

 public:
  void declare(const OptionDeclarations& d) {
    d.add("movement_width", &movement_width_, "Movement encoder width (T2M: 512).", {{4}, {}});
    d.add("text_hidden", &text_hidden_, "Text bi-GRU hidden size (T2M: 512).", {{4}, {}});
    d.add("motion_hidden", &motion_hidden_, "Motion bi-GRU hidden size (T2M: 1024).", {{4}, {}});
    d.add("embedding_dim", &embedding_dim_, "Embedding size (T2M: 512).", {{2}, {}});
  }
};

// The evaluator a run trains (`train evaluator`) and scores with.
struct TextMotionEvaluatorOptions {
  std::string glove;       // folder with our_vab_{data.npy,words.pkl,idx.pkl}; "" = learned word embedding
  // Its own normalisation: Std.npy with the root/foot dims divided by this. 25 is read in
  // the T2M evaluator's distributed statistics (Comp_v6_KLD01/meta/std.npy, as MDM's
  // dataset/t2m_std.npy): 1/25 of Std.npy on those dims (Normalization test
  // EvaluatorStdIsDatasetStdWithFeatBias25); T2M's options default to 5.
  double feat_bias = 25.0;
  EvaluatorOptions network;

  void declare(const OptionDeclarations& d) {
    d.add("glove", &glove,
          "GloVe subset folder (our_vab_data.npy, our_vab_words.pkl, our_vab_idx.pkl); empty = a word "
          "embedding learned over the training captions.",
          {{}, {}, {}, "", "", true});
    d.add("feat_bias", &feat_bias,
          "The evaluator's own normalisation: root and foot-contact std divided by this (25: the ratio in T2M's "
          "evaluator statistics, Comp_v6_KLD01/meta/std.npy, to HumanML3D's Std.npy).",
          {{1e-6}, {1e6}});
    network.declare(d);
  }
};

// Where the composition protocol takes its segments and real references from.
enum class CompositionData {
  kHumanML3D,  // data.root's split: clips and sub-clips (FlowMDM's HumanML3D_Text2MotionDatasetV2)
  kBabel,      // data.sequences/<split>.json: frame-labelled BABEL segments (FlowMDM's BABEL_SingleEval)
};
inline const std::vector<std::pair<std::string, CompositionData>> kCompositionData = {
    {"humanml3d", CompositionData::kHumanML3D}, {"babel", CompositionData::kBabel}};

// The protocols (HumanML3D's text-to-motion evaluation; FlowMDM's composition one).
struct ProtocolOptions {
  std::string evaluator;          // run directory or checkpoint of the evaluator ("" = RUN_DIR/evaluator)
  int64_t repeats = 20;           // repetitions of the text-to-motion protocol
  int64_t batch_size = 32;        // R-precision batch
  int64_t diversity_pairs = 300;
  int64_t mm_samples = 100, mm_repeats = 30, mm_pairs = 10;  // MultiModality
  // Composition (FlowMDM's runners/eval.py and data_loaders/datasets_composition.py).
  int64_t composition_repeats = 10;
  int64_t transition_window = 60;  // frames, centred on a boundary (HumanML3D 60 at 20 fps, BABEL 30)
  CompositionData composition_data = CompositionData::kHumanML3D;
  std::string compositions;  // FlowMDM evaluation file (JSON list of {id, text, lengths, scenario}); "" = draw them
  std::string scenario;      // keep only the file's entries of this scenario ("" = all)
  int64_t composition_count = 32;     // compositions drawn when no file is given ...
  int64_t composition_segments = 32;  // ... of this many segments (FlowMDM's R-precision batch)
  // Real subsequences: lengths within [min, max] frames (HumanML3D 70 ≤ T < 200; BABEL 30–200).
  int64_t reference_min_frames = 70, reference_max_frames = 199;
  double gt_jerk = 0;  // AUJ's reference jerk; 0 = measured on the real transition windows

  void declare(const OptionDeclarations& d) {
    d.add("evaluator", &evaluator,
          "Evaluator run directory or checkpoint scoring this run (empty = RUN_DIR/evaluator), so one "
          "evaluator can score every variant of a sweep.");
    d.add("repeats", &repeats, "Repetitions of a protocol (mean and 95% interval).", {{1}, {}});
    d.add("batch_size", &batch_size, "R-precision batch (rows per distance matrix).", {{2}, {}});
    d.add("diversity_pairs", &diversity_pairs, "Random pairs for Diversity.", {{1}, {}});
    d.add("mm_samples", &mm_samples, "Captions used for MultiModality (0 = skip it).", {{0}, {}});
    d.add("mm_repeats", &mm_repeats, "Motions generated per MultiModality caption.", {{2}, {}});
    d.add("mm_pairs", &mm_pairs, "Pairs per caption for MultiModality.", {{1}, {}});
    d.add("composition_repeats", &composition_repeats, "Repetitions of the composition protocol.", {{1}, {}});
    d.add("transition_window", &transition_window,
          "Frames of each transition window, centred on a boundary (HumanML3D 60 at 20 fps, BABEL 30).", {{4}, {}});
    d.add_choice("composition_data", &composition_data, kCompositionData,
                 "Composition segments and real references: humanml3d (data.root's split: clips and sub-clips) or "
                 "babel (data.sequences/<split>.json, frame labels without 'transition').");
    d.add("compositions", &compositions,
          "FlowMDM evaluation file (JSON list of {id, text[], lengths[], scenario}) to generate; empty = "
          "draw eval.composition_count compositions from the data with the run's seed.",
          {{}, {}, {}, "", "", true});
    d.add("scenario", &scenario, "Only the evaluation file's entries of this scenario (empty = all).");
    d.add("composition_count", &composition_count, "Compositions drawn when no file is given.", {{1}, {}});
    d.add("composition_segments", &composition_segments, "Segments per drawn composition.", {{2}, {}});
    d.add("reference_min_frames", &reference_min_frames,
          "Shortest real subsequence and drawn segment (FlowMDM: HumanML3D 70, BABEL 30).", {{4}, {}});
    d.add("reference_max_frames", &reference_max_frames,
          "Longest real subsequence and drawn segment (FlowMDM: HumanML3D 199, BABEL 200).", {{4}, {}});
    d.add("gt_jerk", &gt_jerk,
          "AUJ's reference jerk; 0 = the mean jerk of the real transition windows (FlowMDM's constants: "
          "0.033031363 HumanML3D, 0.016383045 BABEL).",
          {{0.0}, {}});
  }
};

// What a protocol runs with besides the generator and the evaluator: its own options, the
// run's data options (where the data is, its window and frame rate) and the seed of its
// first repetition.
struct EvaluationOptions {
  ProtocolOptions protocol;
  data::DataOptions data;
  int64_t seed = 0;
};

}  // namespace ms::eval
