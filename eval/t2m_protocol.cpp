#include "eval/t2m_protocol.h"

#include <fmt/format.h>
#include <nlohmann/json.hpp>
#include <spdlog/spdlog.h>

#include <algorithm>

#include "src/util/error.h"
#include "src/util/files.h"
#include "src/util/runtime.h"

namespace ms::eval {

namespace {

// Metrics of one repetition: generated (and real) motions against the texts.
struct Scores {
  std::map<std::string, double> generated, real;
};

void add_matching_scores(std::map<std::string, double>& out, const Eigen::MatrixXd& text, const Eigen::MatrixXd& motion,
                         int batch, int pairs, uint64_t seed) {
  const RPrecision r = r_precision(text, motion, batch, 3);
  for (int k = 0; k < 3; ++k) out["r_precision_top" + std::to_string(k + 1)] = r.top_k[static_cast<size_t>(k)];
  out["mm_dist"] = r.mm_dist;
  out["diversity"] = diversity(motion, std::min<int>(pairs, static_cast<int>(motion.rows())), seed);
}

// Generated motions for `captions` with the given token counts, in batches.
std::vector<motion::FeatureMatrix> generate_all(pipeline::TextToMotion& generator, const std::vector<std::string>& captions,
                                                const std::vector<int64_t>& tokens, int64_t batch) {
  std::vector<motion::FeatureMatrix> motions;
  for (size_t first = 0; first < captions.size(); first += static_cast<size_t>(batch)) {
    const size_t last = std::min(captions.size(), first + static_cast<size_t>(batch));
    const std::vector<std::string> chunk(captions.begin() + first, captions.begin() + last);
    const std::vector<int64_t> lengths(tokens.begin() + first, tokens.begin() + last);
    for (auto& motion : generator.generate(chunk, torch::tensor(lengths))) motions.push_back(std::move(motion));
  }
  return motions;
}

}  // namespace

ProtocolReport evaluate_text_to_motion(const config::Config& c, pipeline::TextToMotion& generator,
                                       TextMotionEvaluator& evaluator, const data::MotionDataset& dataset,
                                       const std::vector<data::TrainingItem>& items) {
  const int batch = static_cast<int>(c.eval.batch_size);
  if (static_cast<int64_t>(items.size()) < batch)
    throw DataError(c.data.root + ": the protocol needs at least eval.batch_size = " + std::to_string(batch) +
                    " test items, the split has " + std::to_string(items.size()));
  std::vector<motion::FeatureMatrix> real_motions;
  std::vector<int64_t> tokens;
  const int64_t per_token = generator.frames_per_token();
  for (const auto& item : items) {
    const motion::FeatureMatrix f = data::item_features(dataset, item);
    const int64_t n = std::min<int64_t>(f.rows(), c.data.max_frames) / per_token;
    real_motions.push_back(f.topRows(n * per_token));
    tokens.push_back(std::max<int64_t>(n, 2));
  }
  const Eigen::MatrixXd real = evaluator.embed_motions(real_motions);

  RepeatedMetrics runs;
  for (int64_t repeat = 0; repeat < c.eval.repeats; ++repeat) {
    const uint64_t seed = static_cast<uint64_t>(c.seed + repeat);
    seed_everything(static_cast<int64_t>(seed));
    std::vector<std::vector<std::string>> caption_tokens;
    std::vector<std::string> captions;
    for (const auto& item : items) {
      const auto& caption = item.captions[static_cast<size_t>(
          torch::randint(static_cast<int64_t>(item.captions.size()), {1}, torch::kInt64).item<int64_t>())];
      captions.push_back(caption.text);
      caption_tokens.push_back(caption.tokens);
    }
    const Eigen::MatrixXd text = evaluator.embed_texts(caption_tokens);
    const Eigen::MatrixXd generated = evaluator.embed_motions(generate_all(generator, captions, tokens, batch));
    Scores s;
    s.generated["fid"] = frechet_distance(generated, real);
    add_matching_scores(s.generated, text, generated, batch, static_cast<int>(c.eval.diversity_pairs), seed);
    add_matching_scores(s.real, text, real, batch, static_cast<int>(c.eval.diversity_pairs), seed);

    const int64_t mm_texts = std::min<int64_t>(c.eval.mm_samples, static_cast<int64_t>(items.size()));
    if (mm_texts > 0) {
      std::vector<Eigen::MatrixXd> per_text;
      for (int64_t i = 0; i < mm_texts; ++i) {
        const std::vector<std::string> same(static_cast<size_t>(c.eval.mm_repeats), captions[static_cast<size_t>(i)]);
        const std::vector<int64_t> lengths(same.size(), tokens[static_cast<size_t>(i)]);
        per_text.push_back(evaluator.embed_motions(generate_all(generator, same, lengths, batch)));
      }
      s.generated["multimodality"] =
          multimodality(per_text, static_cast<int>(std::min(c.eval.mm_pairs, c.eval.mm_repeats)), seed);
    }
    runs.add(s.generated, s.real);
    spdlog::info("eval t2m repeat {}/{}: FID {:.4f}, top-1 {:.3f} (real {:.3f}), MM-Dist {:.3f}", repeat + 1,
                 c.eval.repeats, s.generated["fid"], s.generated["r_precision_top1"], s.real["r_precision_top1"],
                 s.generated["mm_dist"]);
  }
  return runs.report(static_cast<int64_t>(items.size()));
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
  nlohmann::json j = {{"repeats", report.repeats}, {"samples", report.samples}};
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
