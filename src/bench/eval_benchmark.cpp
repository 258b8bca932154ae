#include "src/bench/eval_benchmark.h"

#include <fmt/format.h>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <vector>

#include "eval/evaluator.h"
#include "eval/t2m_protocol.h"
#include "src/bench/measures.h"
#include "src/bench/operator_profile.h"
#include "src/data/packed.h"
#include "src/data/random_humanml3d.h"
#include "src/model/nn/precision.h"
#include "src/pipeline/text_to_motion.h"
#include "src/runtime/compute_throughput.h"
#include "src/stream/compute_bound.h"
#include "src/util/compute_settings.h"
#include "src/util/error.h"
#include "src/util/files.h"
#include "src/util/stopwatch.h"

namespace ms::bench {

namespace fs = std::filesystem;

nlohmann::json benchmark_eval(train::RunConfig c, const c10::Device& device, const EvalBenchmarkOptions& options,
                              const fs::path& scratch) {
  const int motions = options.motions;
  const int64_t repeats = options.repeats > 0 ? options.repeats : c.eval.repeats;
  if (motions < c.eval.batch_size)
    throw UsageError(fmt::format("--motions must be at least eval.batch_size ({})", c.eval.batch_size));
  c.eval.repeats = repeats;
  seed_everything(c.seed);

  // Every clip of the random folder in its test split: the protocol's items.
  const fs::path root = scratch / "HumanML3D";
  data::RandomFolderSpec spec;
  spec.clips = motions;
  auto start = std::chrono::steady_clock::now();
  data::write_random_humanml3d(root, spec);
  write_file_atomic(root / "test.txt", [&](std::ostream& out) { out << read_file(root / "train.txt")
                                                                    << read_file(root / "val.txt")
                                                                    << read_file(root / "test.txt"); });
  c.data.root = root.string();
  const data::MotionDataset dataset = data::load_dataset(root, c.data);
  // Every 10th random caption describes a sub-clip, an item of its own: keep `motions`.
  auto items = data::training_items(dataset, "test", c.data);
  items.resize(std::min(items.size(), static_cast<size_t>(motions)));
  const double data_s = seconds_since(start);

  start = std::chrono::steady_clock::now();
  std::vector<std::string> captions;
  std::vector<std::vector<std::string>> tokens;
  for (const auto& item : items)
    for (const auto& caption : item.captions) {
      captions.push_back(caption.text);
      tokens.push_back(caption.tokens);
    }
  c.evaluator.glove = "";  // a learned vocabulary of the captions: the same network
  eval::TextMotionEvaluator evaluator =
      eval::TextMotionEvaluator::create(c.evaluator, c.data.max_frames, dataset.statistics, tokens, scratch / "evaluator");
  evaluator.model->to(device);
  auto generator = pipeline::TextToMotion::untrained(train::text_to_motion_options(c), device, captions);
  const double models_s = seconds_since(start);

  OperatorProfile profile(options.profile);
  start = std::chrono::steady_clock::now();
  const eval::ProtocolReport report =
      eval::evaluate_text_to_motion(train::evaluation_options(c), *generator, evaluator, dataset, items);
  const double protocol_s = seconds_since(start);
  const int64_t mm_items = std::min<int64_t>(c.eval.mm_samples, report.samples);
  const int64_t generated = repeats * (report.samples + mm_items * c.eval.mm_repeats);
  profile.write("motion", static_cast<double>(generated));

  // The compute bound: every generated motion's work counted from the model sizes (as
  // `bench stream` counts a segment's: text encoder, guided mask and residual passes, the
  // whole decoder) at the items' mean length and caption tokens, over the matrix-product
  // throughput at a generation batch's rows. Scoring with the evaluator is left out.
  double frames = 0, text_tokens = 0;
  for (const auto& item : items) {
    frames += item.length();
    text_tokens += static_cast<double>(generator->mask_text().token_ids(item.captions.front().text).size());
  }
  const double n = static_cast<double>(items.size());
  const int64_t motion_tokens =
      std::max<int64_t>(std::llround(frames / n / static_cast<double>(generator->frames_per_token())), 2);
  const double flop_per_motion =
      2.0 * stream::first_frame_macs(std::llround(text_tokens / n), motion_tokens, 0, *generator, motion_tokens);
  const model::TransformerOptions& mask = c.mask.backbone();
  const double gflops = runtime::matmul_gflops(2 * c.eval.batch_size * motion_tokens / mask.compression(), mask.width(),
                                              mask.ffn_width(), c.precision, device, runtime::Products::kInference);
  const double bound_s = flop_per_motion * static_cast<double>(generated) / (gflops * 1e9);
  // The rest of the protocol beside the evaluator is generation (the metrics' arithmetic
  // takes well under a second); the evaluator scores in float32 whatever the precision.
  const double evaluator_s = evaluator.embedding_seconds(), generation_s = protocol_s - evaluator_s;

  return {{"precision", model::precision_name(c.precision)},
          {"threads", c.threads},
          {"thread_environment", thread_environment()},
          {"test_items", static_cast<int64_t>(items.size())},
          {"scored_per_repeat", report.samples},
          {"repeats", repeats},
          {"motions_generated", generated},
          {"protocol_s", protocol_s},
          {"evaluator_s", evaluator_s},
          {"generation_s", generation_s},
          {"seconds_per_repeat", protocol_s / static_cast<double>(repeats)},
          {"projected_20_repeats_s", protocol_s / static_cast<double>(repeats) * 20.0},
          {"motions_per_s", static_cast<double>(generated) / protocol_s},
          {"gflop_per_motion", flop_per_motion / 1e9},
          {"matmul_gflops_per_s", gflops},
          {"compute_bound_s", bound_s},
          {"protocol_over_bound", protocol_s / bound_s},
          {"generation_over_bound", generation_s / bound_s},
          {"compute_bound_20_repeats_s", bound_s / static_cast<double>(repeats) * 20.0},
          {"write_and_load_data_s", data_s},
          {"build_models_s", models_s},
          {"peak_resident_mb", peak_resident_mb()}};
}

}  // namespace ms::bench
