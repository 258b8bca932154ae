#include "eval/t2m_protocol.h"

#include <fmt/format.h>
#include <nlohmann/json.hpp>
#include <spdlog/spdlog.h>

#include <algorithm>
#include <numeric>
#include <stdexcept>

#include "src/util/build_commit.h"
#include "src/util/error.h"
#include "src/util/files.h"
#include "src/util/compute_settings.h"

namespace ms::eval {

namespace {

std::vector<motion::FeatureMatrix> real_crops(const EvaluationSet& set, const std::vector<motion::FeatureMatrix>& features) {
  std::vector<motion::FeatureMatrix> crops;
  for (size_t i = 0; i < set.items.size(); ++i)
    crops.push_back(features[set.items[i]].middleRows(set.crops[i].start, set.crops[i].length));
  return crops;
}

// An evaluation set's real crops, its captions (text and evaluator tokens) and token counts.
struct DrawnItems {
  std::vector<motion::FeatureMatrix> real;
  std::vector<std::string> captions;
  std::vector<std::vector<std::string>> caption_tokens;
  std::vector<int64_t> tokens;
};

DrawnItems drawn_items(const EvaluationSet& set, const std::vector<motion::FeatureMatrix>& features,
                       const std::vector<data::TrainingItem>& items, int64_t frames_per_token) {
  DrawnItems d;
  d.real = real_crops(set, features);
  for (size_t i = 0; i < set.items.size(); ++i) {
    const data::Caption& caption = items[set.items[i]].captions[set.captions[i]];
    d.captions.push_back(caption.text);
    d.caption_tokens.push_back(caption.tokens);
    d.tokens.push_back(std::max<int64_t>(set.crops[i].length / frames_per_token, 2));
  }
  return d;
}

}  // namespace

std::vector<motion::FeatureMatrix> generate_motions(pipeline::TextToMotion& generator, const std::vector<std::string>& captions,
                                                    const std::vector<int64_t>& tokens, int64_t batch) {
  if (tokens.size() != captions.size() || batch < 1)
    throw std::invalid_argument("generate_motions: " + std::to_string(captions.size()) + " captions, " +
                                std::to_string(tokens.size()) + " token counts, batches of " + std::to_string(batch));
  std::vector<size_t> order(captions.size());
  std::iota(order.begin(), order.end(), size_t{0});
  std::stable_sort(order.begin(), order.end(), [&](size_t a, size_t b) { return tokens[a] > tokens[b]; });
  std::vector<motion::FeatureMatrix> motions(captions.size());
  for (size_t first = 0; first < order.size(); first += static_cast<size_t>(batch)) {
    const size_t last = std::min(order.size(), first + static_cast<size_t>(batch));
    std::vector<std::string> chunk;
    std::vector<int64_t> lengths;
    for (size_t i = first; i < last; ++i) {
      chunk.push_back(captions[order[i]]);
      lengths.push_back(tokens[order[i]]);
    }
    std::vector<motion::FeatureMatrix> generated = generator.generate(chunk, torch::tensor(lengths));
    for (size_t i = first; i < last; ++i) motions[order[i]] = std::move(generated[i - first]);
  }
  return motions;
}

Crop draw_crop(int64_t frames, int64_t unit, std::mt19937_64& rng) {
  if (frames < unit)
    throw DataError("draw_crop: " + std::to_string(frames) + " frames, fewer than one unit of " + std::to_string(unit));
  const bool shorter = uniform_index(rng, 3) == 2;  // np.random.choice(['single', 'single', 'double'])
  const int64_t units = frames / unit - (shorter && frames / unit > 1 ? 1 : 0);
  Crop crop;
  crop.length = units * unit;
  crop.start = uniform_index(rng, frames - crop.length + 1);  // random.randint(0, len - m_length), inclusive
  return crop;
}

EvaluationSet draw_evaluation_set(const std::vector<int64_t>& frames, const std::vector<int64_t>& caption_counts,
                                  int64_t batch, int64_t unit, std::mt19937_64& rng) {
  const int64_t n = static_cast<int64_t>(frames.size());
  if (static_cast<int64_t>(caption_counts.size()) != n)
    throw DataError("draw_evaluation_set: " + std::to_string(n) + " items but " +
                    std::to_string(caption_counts.size()) + " caption counts");
  if (batch < 1 || n < batch)
    throw DataError("draw_evaluation_set: " + std::to_string(n) + " items, fewer than one batch of " +
                    std::to_string(batch));
  EvaluationSet set;
  for (int64_t i : sample_without_replacement(n, n / batch * batch, rng)) set.items.push_back(static_cast<size_t>(i));
  for (size_t i : set.items) {
    if (caption_counts[i] < 1) throw DataError("draw_evaluation_set: item " + std::to_string(i) + " has no caption");
    set.captions.push_back(static_cast<size_t>(uniform_index(rng, caption_counts[i])));
    set.crops.push_back(draw_crop(frames[i], unit, rng));
  }
  return set;
}

std::map<std::string, double> matching_scores(const Eigen::MatrixXd& text, const Eigen::MatrixXd& motion, int batch,
                                              int pairs, uint64_t seed, const std::vector<std::string>* captions,
                                              const std::string& prefix) {
  std::map<std::string, double> out;
  const bool drop_last = text.rows() % batch != 0 && text.rows() % batch < 3;
  const RPrecision r = r_precision(text, motion, batch, 3, drop_last, captions);
  for (int k = 0; k < 3; ++k) out[prefix + "r_precision_top" + std::to_string(k + 1)] = r.top_k[static_cast<size_t>(k)];
  out[prefix + "mm_dist"] = r.mm_dist;
  out[prefix + "diversity"] = diversity(motion, std::min<int>(pairs, static_cast<int>(motion.rows())), seed);
  return out;
}

ProtocolReport evaluate_text_to_motion(const EvaluationOptions& o, pipeline::TextToMotion& generator,
                                       TextMotionEvaluator& evaluator, const data::MotionDataset& dataset,
                                       const std::vector<data::TrainingItem>& items) {
  const int batch = static_cast<int>(o.protocol.batch_size);
  if (static_cast<int64_t>(items.size()) < batch)
    throw DataError(o.data.root + ": the protocol needs at least eval.batch_size = " + std::to_string(batch) +
                    " test items, the split has " + std::to_string(items.size()));
  std::vector<motion::FeatureMatrix> features;
  std::vector<int64_t> frames, caption_counts;
  for (const auto& item : items) {
    const motion::FeatureMatrix f = data::item_features(dataset, item);
    features.push_back(f.topRows(std::min<int64_t>(f.rows(), o.data.max_frames)));
    frames.push_back(features.back().rows());
    caption_counts.push_back(static_cast<int64_t>(item.captions.size()));
  }
  const int pairs = static_cast<int>(o.protocol.diversity_pairs);

  RepeatedMetrics runs;
  int64_t scored = 0;
  for (int64_t repeat = 0; repeat < o.protocol.repeats; ++repeat) {
    const uint64_t seed = static_cast<uint64_t>(o.seed + repeat);
    seed_everything(static_cast<int64_t>(seed));
    std::mt19937_64 rng(seed);
    const EvaluationSet set = draw_evaluation_set(frames, caption_counts, batch, kUnitLength, rng);
    const EvaluationSet second = draw_evaluation_set(frames, caption_counts, batch, kUnitLength, rng);
    const DrawnItems drawn = drawn_items(set, features, items, generator.frames_per_token());
    scored = static_cast<int64_t>(set.items.size());

    const Eigen::MatrixXd text = evaluator.embed_texts(drawn.caption_tokens);
    const Eigen::MatrixXd real = evaluator.embed_motions(drawn.real);
    const Eigen::MatrixXd generated =
        evaluator.embed_motions(generate_motions(generator, drawn.captions, drawn.tokens, batch));
    std::map<std::string, double> g = matching_scores(text, generated, batch, pairs, seed);
    std::map<std::string, double> r = matching_scores(text, real, batch, pairs, seed);
    g["fid"] = frechet_distance(generated, real);
    r["fid"] = frechet_distance(real, evaluator.embed_motions(real_crops(second, features)));

    const int64_t mm_items = std::min<int64_t>(o.protocol.mm_samples, scored);
    if (mm_items > 0) {
      std::vector<Eigen::MatrixXd> per_text;
      for (int64_t i : sample_without_replacement(scored, mm_items, rng)) {
        const size_t at = static_cast<size_t>(i);
        const std::vector<std::string> same(static_cast<size_t>(o.protocol.mm_repeats), drawn.captions[at]);
        const std::vector<int64_t> lengths(same.size(), drawn.tokens[at]);
        per_text.push_back(evaluator.embed_motions(generate_motions(generator, same, lengths, batch)));
      }
      g["multimodality"] =
          multimodality(per_text, static_cast<int>(std::min(o.protocol.mm_pairs, o.protocol.mm_repeats)), seed);
    }
    runs.add(g, r);
    spdlog::info("eval t2m repeat {}/{}: FID {:.4f}, top-1 {:.3f} (real {:.3f}), MM-Dist {:.3f}", repeat + 1,
                 o.protocol.repeats, g["fid"], g["r_precision_top1"], r["r_precision_top1"], g["mm_dist"]);
  }
  return runs.report(scored);
}

void RepeatedMetrics::add(const std::map<std::string, double>& generated_run,
                          const std::map<std::string, double>& real_run) {
  for (const auto& [k, v] : generated_run) generated[k].push_back(v);
  for (const auto& [k, v] : real_run) real[k].push_back(v);
}

ProtocolReport RepeatedMetrics::report(int64_t samples) const {
  ProtocolReport report;
  report.samples = samples;
  for (const auto& [k, v] : generated) {
    report.generated[k] = mean_ci(v);
    report.repeats = std::max<int64_t>(report.repeats, static_cast<int64_t>(v.size()));
  }
  for (const auto& [k, v] : real) report.real[k] = mean_ci(v);
  return report;
}

std::string write_report(const ProtocolReport& report, const std::filesystem::path& dir, const std::string& name) {
  nlohmann::json j = {{"repeats", report.repeats}, {"samples", report.samples}, {"commit", build_commit()}};
  for (const auto& [row, metrics] : {std::pair{"generated", &report.generated}, std::pair{"real", &report.real}})
    for (const auto& [k, v] : *metrics) j[row][k] = {{"mean", v.mean}, {"ci95", v.ci95}};
  std::vector<std::string> keys;
  for (const auto& [k, v] : report.generated) keys.push_back(k);
  std::string table = "| motions |";
  for (const auto& k : keys) table += " " + k + " |";
  table += "\n|---|";
  for (size_t i = 0; i < keys.size(); ++i) table += "---|";
  table += "\n";
  for (const auto& [row, metrics] : {std::pair{"generated", &report.generated}, std::pair{"real", &report.real}}) {
    table += std::string("| ") + row + " |";
    for (const auto& k : keys) {
      auto it = metrics->find(k);
      table += it == metrics->end() ? " – |" : fmt::format(" {:.3f} ± {:.3f} |", it->second.mean, it->second.ci95);
    }
    table += "\n";
  }
  write_file_atomic(dir / (name + ".json"), [&](std::ostream& out) { out << j.dump(2) << "\n"; });
  write_file_atomic(dir / (name + ".md"), [&](std::ostream& out) {
    out << "Repeats: " << report.repeats << ", samples: " << report.samples << " (mean ± 95% interval)\n\n" << table;
  });
  return table;
}

}  // namespace ms::eval
