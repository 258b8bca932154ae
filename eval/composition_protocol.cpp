#include "eval/composition_protocol.h"

#include <nlohmann/json.hpp>
#include <spdlog/spdlog.h>

#include <unordered_map>

#include "eval/jerk.h"
#include "src/data/babel.h"
#include "src/stream/motion_stream.h"
#include "src/text/word_vocabulary.h"
#include "src/util/error.h"
#include "src/util/files.h"
#include "src/util/compute_settings.h"

namespace ms::eval {

namespace {

// Evaluator tokens (word/POS) of a segment text: the dataset caption with the same text
// when there is one, else its words tagged OTHER (VIP words still get their class).
class CaptionTokens {
 public:
  explicit CaptionTokens(const data::MotionDataset& dataset) {
    for (const auto& clip : dataset.clips)
      for (const auto& caption : clip.captions) known_.emplace(caption.text, caption.tokens);
  }
  std::vector<std::string> operator()(const std::string& text) const {
    if (auto it = known_.find(text); it != known_.end()) return it->second;
    std::vector<std::string> tokens;
    for (const auto& word : text::WordVocabulary::split(text)) tokens.push_back(word + "/OTHER");
    return tokens;
  }

 private:
  std::unordered_map<std::string, std::vector<std::string>> known_;
};

// `window` frames of `frames` starting uniformly in [0, frames - window] (inclusive when
// `inclusive`, as random.randint; else np.random.randint's exclusive bound, 0 when equal).
motion::FeatureMatrix random_crop(const motion::FeatureMatrix& frames, int64_t window, bool inclusive,
                                  std::mt19937_64& rng) {
  const int64_t room = frames.rows() - window;
  const int64_t start = room == 0 ? 0 : uniform_index(rng, inclusive ? room + 1 : room);
  return frames.middleRows(start, window);
}

void add_humanml3d_references(CompositionReferences& refs, const EvaluationOptions& o,
                              const data::MotionDataset& dataset, const std::string& split, std::mt19937_64& rng) {
  data::DataOptions bounds = o.data;
  bounds.min_frames = static_cast<int>(o.protocol.reference_min_frames);
  bounds.max_source_frames = bounds.max_frames = static_cast<int>(o.protocol.reference_max_frames);
  for (const auto& item : data::training_items(dataset, split, bounds)) {
    const auto& caption = item.captions[static_cast<size_t>(uniform_index(rng, static_cast<int64_t>(item.captions.size())))];
    refs.segments.push_back(data::item_features(dataset, item));
    refs.texts.push_back(caption.text);
    refs.tokens.push_back(caption.tokens);
  }
  bounds.min_frames = static_cast<int>(o.protocol.transition_window);
  for (const auto& item : data::training_items(dataset, split, bounds))
    refs.transitions.push_back(random_crop(data::item_features(dataset, item), o.protocol.transition_window, true, rng));
}

void add_babel_references(CompositionReferences& refs, const EvaluationOptions& o, const data::MotionDataset& dataset,
                          const std::string& split, std::mt19937_64& rng) {
  if (o.data.sequences.empty()) throw UsageError("data.sequences: eval.composition_data=babel needs sequences");
  data::BabelOptions options;
  options.features_dir = std::filesystem::path(o.data.sequences) / "features";
  options.fps = o.data.fps;
  options.keep_transitions = false;
  options.on_bad_features = o.data.on_bad_clip;
  const data::BabelDataset babel = data::load_babel(std::filesystem::path(o.data.sequences) / (split + ".json"), options);
  const CaptionTokens tokens_of(dataset);
  const int64_t window = o.protocol.transition_window;
  for (const auto& sequence : babel.sequences) {
    if (!sequence.frame_labelled) continue;  // FlowMDM skips sequences without frame labels
    for (const auto& segment : sequence.segments) {
      if (segment.length() < o.protocol.reference_min_frames || segment.length() > o.protocol.reference_max_frames) continue;
      refs.segments.push_back(sequence.features.middleRows(segment.start_frame, segment.length()));
      refs.texts.push_back(segment.text);
      refs.tokens.push_back(tokens_of(segment.text));
    }
    for (int64_t i = 0; i < sequence.features.rows() / window; ++i)
      refs.transitions.push_back(random_crop(sequence.features, window, false, rng));
  }
}

const nlohmann::json& member(const nlohmann::json& entry, const char* key, const std::string& where, bool list) {
  if (!entry.contains(key)) throw DataError(where + ": no \"" + key + "\"");
  if (list && !entry[key].is_array()) throw DataError(where + ": \"" + key + "\" is not a list");
  return entry[key];
}

struct GeneratedComposition {
  std::vector<motion::FeatureMatrix> segments;
  std::vector<size_t> segment_index;  // into the composition's texts
  std::vector<motion::FeatureMatrix> windows;
  int64_t short_segments = 0, windows_left_out = 0;
};

GeneratedComposition generate_composition(pipeline::TextToMotion& generator, const Composition& composition,
                                          double fps, int window) {
  stream::Recording recording;
  stream::MotionStream motion_stream(generator, {4}, [&](const stream::FrameChunk& chunk) { recording.append(chunk); });
  for (size_t i = 0; i < composition.texts.size(); ++i)
    motion_stream.generate({composition.texts[i], static_cast<double>(composition.lengths[i]) / fps});
  std::vector<int64_t> lengths;
  for (const auto& s : recording.segments) lengths.push_back(s.end_frame - s.first_frame);
  const CompositionLayout layout = composition_layout(lengths, window);
  GeneratedComposition g;
  for (size_t i = 0; i < lengths.size(); ++i) {
    if (lengths[i] < kUnitLength) {
      ++g.short_segments;
      continue;
    }
    g.segments.push_back(recording.features.middleRows(layout.segment_starts[i], lengths[i]));
    g.segment_index.push_back(i);
  }
  for (int64_t start : layout.window_starts) {
    if (start < 0 || start + window > recording.features.rows())
      ++g.windows_left_out;
    else
      g.windows.push_back(recording.features.middleRows(start, window));
  }
  return g;
}

std::vector<Eigen::MatrixXd> joints_of(const std::vector<motion::FeatureMatrix>& windows) {
  std::vector<Eigen::MatrixXd> joints;
  for (const auto& w : windows) joints.push_back(motion::recover_joints(w).cast<double>());  // each on its own
  return joints;
}

}  // namespace

std::vector<Composition> read_compositions(const std::filesystem::path& file, const std::string& scenario) {
  nlohmann::json root;
  try {
    root = nlohmann::json::parse(read_file(file));
  } catch (const nlohmann::json::exception& e) {
    throw DataError(file.string() + ": not JSON (" + e.what() + ")");
  }
  if (!root.is_array()) throw DataError(file.string() + ": a FlowMDM evaluation file is a JSON list of entries");
  std::vector<Composition> compositions;
  for (size_t n = 0; n < root.size(); ++n) {
    const std::string where = file.string() + ": entry " + std::to_string(n);
    const nlohmann::json& entry = root[n];
    if (!entry.is_object()) throw DataError(where + ": not an object");
    try {
      Composition c;
      c.id = member(entry, "id", where, false).get<int64_t>();
      c.texts = member(entry, "text", where, true).get<std::vector<std::string>>();
      for (const auto& length : member(entry, "lengths", where, true)) c.lengths.push_back(length.get<int64_t>());
      if (entry.contains("scenario")) c.scenario = entry["scenario"].get<std::string>();
      if (c.texts.empty() || c.texts.size() != c.lengths.size())
        throw DataError(where + ": \"text\" has " + std::to_string(c.texts.size()) + " entries and \"lengths\" " +
                        std::to_string(c.lengths.size()) + "; both need one per segment");
      for (size_t i = 0; i < c.lengths.size(); ++i)
        if (c.lengths[i] < 1) throw DataError(where + ": \"lengths\"[" + std::to_string(i) + "] is not a frame count");
      if (scenario.empty() || c.scenario.empty() || c.scenario == scenario) compositions.push_back(std::move(c));
    } catch (const nlohmann::json::exception& e) {
      throw DataError(where + ": id, text, lengths or scenario of the wrong type (" + e.what() + ")");
    }
  }
  if (compositions.empty())
    throw DataError(file.string() + ": no entries" + (scenario.empty() ? "" : " of scenario " + scenario));
  return compositions;
}

void write_compositions(const std::vector<Composition>& compositions, const std::filesystem::path& file) {
  nlohmann::json root = nlohmann::json::array();
  for (const auto& c : compositions) {
    nlohmann::json entry = {{"id", c.id}, {"text", c.texts}, {"lengths", c.lengths}};
    if (!c.scenario.empty()) entry["scenario"] = c.scenario;
    root.push_back(std::move(entry));
  }
  write_file_atomic(file, [&](std::ostream& out) { out << root.dump(1) << "\n"; });
}

CompositionReferences composition_references(const EvaluationOptions& o, const data::MotionDataset& dataset,
                                             const std::string& split, std::mt19937_64& rng) {
  CompositionReferences refs;
  if (o.protocol.composition_data == CompositionData::kBabel)
    add_babel_references(refs, o, dataset, split, rng);
  else
    add_humanml3d_references(refs, o, dataset, split, rng);
  if (refs.segments.size() < 3 || refs.transitions.size() < 2)
    throw DataError("composition references of split " + split + ": " + std::to_string(refs.segments.size()) +
                    " real subsequences of " + std::to_string(o.protocol.reference_min_frames) + ".." +
                    std::to_string(o.protocol.reference_max_frames) + " frames and " +
                    std::to_string(refs.transitions.size()) + " transition crops of " +
                    std::to_string(o.protocol.transition_window) + " frames; need at least 3 and 2");
  return refs;
}

std::vector<Composition> draw_compositions(const CompositionReferences& references, int64_t count, int64_t segments,
                                           std::mt19937_64& rng) {
  std::vector<Composition> compositions;
  for (int64_t id = 0; id < count; ++id) {
    Composition c;
    c.id = id;
    for (int64_t s = 0; s < segments; ++s) {
      const auto pick = static_cast<size_t>(uniform_index(rng, static_cast<int64_t>(references.segments.size())));
      c.texts.push_back(references.texts[pick]);
      c.lengths.push_back(references.segments[pick].rows());
    }
    compositions.push_back(std::move(c));
  }
  return compositions;
}

CompositionLayout composition_layout(const std::vector<int64_t>& lengths, int window) {
  CompositionLayout layout;
  int64_t at = 0;
  for (size_t i = 0; i < lengths.size(); ++i) {
    layout.segment_starts.push_back(at);
    at += lengths[i];
    if (i + 1 < lengths.size()) layout.window_starts.push_back(transition_window_start(at, window));
  }
  return layout;
}

ProtocolReport evaluate_composition(const EvaluationOptions& o, pipeline::TextToMotion& generator,
                                    TextMotionEvaluator& evaluator, const data::MotionDataset& dataset,
                                    const std::string& split) {
  std::mt19937_64 rng(static_cast<uint64_t>(o.seed));
  const CompositionReferences refs = composition_references(o, dataset, split, rng);
  const std::vector<Composition> compositions =
      o.protocol.compositions.empty()
          ? draw_compositions(refs, o.protocol.composition_count, o.protocol.composition_segments, rng)
          : read_compositions(o.protocol.compositions, o.protocol.scenario);
  const CaptionTokens tokens_of(dataset);
  const int window = static_cast<int>(o.protocol.transition_window);
  const int batch = static_cast<int>(o.protocol.batch_size);
  const int pairs = static_cast<int>(o.protocol.diversity_pairs);

  const Eigen::MatrixXd real_segments = evaluator.embed_motions(refs.segments);
  const Eigen::MatrixXd real_texts = evaluator.embed_texts(refs.tokens);
  const Eigen::MatrixXd real_windows = evaluator.embed_motions(refs.transitions);
  const std::vector<Eigen::MatrixXd> real_joints = joints_of(refs.transitions);
  const double gt_jerk = o.protocol.gt_jerk > 0 ? o.protocol.gt_jerk : mean_jerk(real_joints);

  RepeatedMetrics runs;
  int64_t segments_scored = 0;
  for (int64_t repeat = 0; repeat < o.protocol.composition_repeats; ++repeat) {
    const uint64_t seed = static_cast<uint64_t>(o.seed + repeat);
    seed_everything(static_cast<int64_t>(seed));
    std::vector<motion::FeatureMatrix> segments, windows;
    std::vector<std::string> texts;
    std::vector<std::vector<std::string>> tokens;
    int64_t short_segments = 0, left_out = 0;
    for (const Composition& composition : compositions) {
      GeneratedComposition g = generate_composition(generator, composition, o.data.fps, window);
      for (size_t i = 0; i < g.segments.size(); ++i) {
        segments.push_back(std::move(g.segments[i]));
        texts.push_back(composition.texts[g.segment_index[i]]);
        tokens.push_back(tokens_of(texts.back()));
      }
      for (auto& w : g.windows) windows.push_back(std::move(w));
      short_segments += g.short_segments;
      left_out += g.windows_left_out;
    }
    if (segments.size() < 3 || windows.size() < 2)
      throw DataError("eval composition: " + std::to_string(segments.size()) + " generated segments and " +
                      std::to_string(windows.size()) + " transition windows to score; need at least 3 and 2");
    if (short_segments + left_out > 0)
      spdlog::warn("eval composition: {} generated segments under {} frames and {} transition windows that do not "
                   "fit were left out", short_segments, kUnitLength, left_out);
    segments_scored = static_cast<int64_t>(segments.size());

    const Eigen::MatrixXd text = evaluator.embed_texts(tokens);
    const Eigen::MatrixXd generated = evaluator.embed_motions(segments);
    const Eigen::MatrixXd generated_windows = evaluator.embed_motions(windows);
    // R-precision over batches in composition order (FlowMDM: shuffle=False, drop_last=False).
    std::map<std::string, double> g = matching_scores(text, generated, batch, pairs, seed, &texts, "subseq_");
    std::map<std::string, double> r =
        matching_scores(real_texts, real_segments, batch, pairs, seed, &refs.texts, "subseq_");
    g["subseq_fid"] = frechet_distance(generated, real_segments);
    g["trans_fid"] = frechet_distance(generated_windows, real_windows);
    g["trans_diversity"] = diversity(generated_windows, std::min<int>(pairs, static_cast<int>(windows.size())), seed);
    r["trans_diversity"] = diversity(real_windows, std::min<int>(pairs, static_cast<int>(real_windows.rows())), seed);
    const TransitionJerk jerk = transition_jerk(joints_of(windows), gt_jerk);
    g["peak_jerk"] = jerk.peak_jerk;
    g["auj"] = jerk.auj;
    const TransitionJerk real_jerk = transition_jerk(real_joints, gt_jerk);
    r["peak_jerk"] = real_jerk.peak_jerk;
    r["auj"] = real_jerk.auj;
    r["gt_mean_jerk"] = gt_jerk;
    g["segments_left_out"] = static_cast<double>(short_segments);
    g["windows_left_out"] = static_cast<double>(left_out);
    runs.add(g, r);
    spdlog::info("eval composition repeat {}/{}: subsequence FID {:.4f}, transition FID {:.4f}, PJ {:.4f}, AUJ {:.4f}",
                 repeat + 1, o.protocol.composition_repeats, g["subseq_fid"], g["trans_fid"], g["peak_jerk"], g["auj"]);
  }
  return runs.report(segments_scored);
}

}  // namespace ms::eval
