#include "eval/composition_protocol.h"

#include <spdlog/spdlog.h>

#include <unordered_map>

#include "eval/jerk.h"
#include "src/data/babel.h"
#include "src/stream/motion_stream.h"
#include "src/text/word_vocabulary.h"
#include "src/util/error.h"
#include "src/util/runtime.h"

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

struct Windows {
  std::vector<motion::FeatureMatrix> features;
  std::vector<Eigen::MatrixXd> joints;  // each window recovered on its own, as FlowMDM does
  int64_t left_out = 0;
};

Windows transition_windows_of(const motion::FeatureMatrix& motion, const std::vector<int64_t>& boundaries, int window) {
  Windows w;
  for (int64_t boundary : boundaries) {
    const int64_t start = transition_window_start(boundary, window);
    if (start < 0 || start + window > motion.rows()) {
      ++w.left_out;
      continue;
    }
    w.features.push_back(motion.middleRows(start, window));
    w.joints.push_back(motion::recover_joints(w.features.back()).cast<double>());
  }
  return w;
}

void append(Windows& into, Windows&& from) {
  for (auto& f : from.features) into.features.push_back(std::move(f));
  for (auto& j : from.joints) into.joints.push_back(std::move(j));
  into.left_out += from.left_out;
}

}  // namespace

ProtocolReport evaluate_composition(const config::Config& c, pipeline::TextToMotion& generator,
                                    TextMotionEvaluator& evaluator, const data::MotionDataset& captions_source,
                                    const std::string& split) {
  if (c.data.sequences.empty()) throw UsageError("data.sequences: the composition protocol needs sequences");
  const std::filesystem::path file = std::filesystem::path(c.data.sequences) / (split + ".json");
  data::BabelOptions options;
  options.features_dir = std::filesystem::path(c.data.sequences) / "features";
  options.fps = c.data.fps;
  const data::BabelDataset sequences = data::load_babel(file, options);
  const CaptionTokens tokens_of(captions_source);
  const int window = static_cast<int>(c.eval.transition_window);

  // Real segments and windows, once.
  std::vector<motion::FeatureMatrix> real_segments;
  std::vector<std::string> texts;
  std::vector<std::vector<std::string>> tokens;
  std::vector<double> seconds;
  Windows real_windows;
  for (const auto& s : sequences.sequences) {
    std::vector<int64_t> boundaries;
    for (size_t i = 0; i < s.segments.size(); ++i) {
      const auto& segment = s.segments[i];
      real_segments.push_back(s.features.middleRows(segment.start_frame, segment.length()));
      texts.push_back(segment.text);
      tokens.push_back(tokens_of(segment.text));
      seconds.push_back(static_cast<double>(segment.length()) / c.data.fps);
      if (i > 0) boundaries.push_back(segment.start_frame);
    }
    append(real_windows, transition_windows_of(s.features, boundaries, window));
  }
  const int64_t n = static_cast<int64_t>(real_segments.size());
  if (n < 3 || real_windows.features.size() < 2)
    throw DataError(file.string() + ": too few segments (" + std::to_string(n) + ") or transitions to evaluate");
  const Eigen::MatrixXd real_segment_embeddings = evaluator.embed_motions(real_segments);
  const Eigen::MatrixXd real_window_embeddings = evaluator.embed_motions(real_windows.features);
  const double gt_mean_jerk = mean_jerk(real_windows.joints);
  const int batch = static_cast<int>(std::min<int64_t>(c.eval.batch_size, n));
  const auto pairs = [&](int64_t rows) { return static_cast<int>(std::min<int64_t>(c.eval.diversity_pairs, rows)); };

  RepeatedMetrics runs;
  int64_t left_out = 0;
  for (int64_t repeat = 0; repeat < c.eval.composition_repeats; ++repeat) {
    const uint64_t seed = static_cast<uint64_t>(c.seed + repeat);
    seed_everything(static_cast<int64_t>(seed));
    std::vector<motion::FeatureMatrix> generated_segments;
    Windows generated_windows;
    size_t at = 0;
    for (const auto& s : sequences.sequences) {
      stream::Recording recording;
      stream::MotionStream motion_stream(generator, {4}, [&](const stream::FrameChunk& chunk) { recording.append(chunk); });
      for (size_t i = 0; i < s.segments.size(); ++i) motion_stream.generate({texts[at + i], seconds[at + i]});
      std::vector<int64_t> boundaries;
      for (size_t i = 0; i < recording.segments.size(); ++i) {
        generated_segments.push_back(recording.segment_features(i));
        if (i > 0) boundaries.push_back(recording.segments[i].first_frame);
      }
      append(generated_windows, transition_windows_of(recording.features, boundaries, window));
      at += s.segments.size();
    }
    left_out = generated_windows.left_out;
    const Eigen::MatrixXd text = evaluator.embed_texts(tokens);
    const Eigen::MatrixXd segments = evaluator.embed_motions(generated_segments);
    std::map<std::string, double> g, r;
    g["subseq_fid"] = frechet_distance(segments, real_segment_embeddings);
    for (auto [out, motion] : {std::pair{&g, &segments}, std::pair{&r, &real_segment_embeddings}}) {
      const RPrecision rp = r_precision(text, *motion, batch, 3);
      for (int k = 0; k < 3; ++k) (*out)["subseq_r_precision_top" + std::to_string(k + 1)] = rp.top_k[static_cast<size_t>(k)];
      (*out)["subseq_mm_dist"] = rp.mm_dist;
      (*out)["subseq_diversity"] = diversity(*motion, pairs(motion->rows()), seed);
    }
    if (generated_windows.features.size() >= 2) {
      const Eigen::MatrixXd windows = evaluator.embed_motions(generated_windows.features);
      g["trans_fid"] = frechet_distance(windows, real_window_embeddings);
      g["trans_diversity"] = diversity(windows, pairs(windows.rows()), seed);
      const TransitionJerk jerk = transition_jerk(generated_windows.joints, gt_mean_jerk);
      g["peak_jerk"] = jerk.peak_jerk;
      g["auj"] = jerk.auj;
    }
    r["trans_diversity"] = diversity(real_window_embeddings, pairs(real_window_embeddings.rows()), seed);
    const TransitionJerk real_jerk = transition_jerk(real_windows.joints, gt_mean_jerk);
    r["peak_jerk"] = real_jerk.peak_jerk;
    r["auj"] = real_jerk.auj;
    r["gt_mean_jerk"] = gt_mean_jerk;
    runs.add(g, r);
    spdlog::info("eval composition repeat {}/{}: subsequence FID {:.4f}, transition FID {:.4f}, PJ {:.4f}, AUJ {:.4f}",
                 repeat + 1, c.eval.composition_repeats, g["subseq_fid"], g.count("trans_fid") ? g["trans_fid"] : NAN,
                 g["peak_jerk"], g["auj"]);
  }
  if (left_out + real_windows.left_out > 0)
    spdlog::warn("eval composition: {} generated and {} real transition windows did not fit and were left out",
                 left_out, real_windows.left_out);
  return runs.report(n);
}

}  // namespace ms::eval
