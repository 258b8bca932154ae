// motionstream bench eval: the whole text-to-motion protocol (`eval t2m`, generation
// included) at the paper's scale, timed: a test split of HumanML3D's size (4,384 motions,
// random features and captions) scored with paper-size models at random weights, both the
// generator and the evaluator. The work does not depend on the weights' values, so this is
// what a trained run costs on this machine; against the compute bound of its generation.
#include <fmt/format.h>
#include <nlohmann/json.hpp>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <iostream>

#include "eval/evaluator.h"
#include "eval/t2m_protocol.h"
#include "src/cli/bench_output.h"
#include "src/cli/command_context.h"
#include "src/cli/operator_profile.h"
#include "src/cli/process_policy.h"
#include "src/data/packed.h"
#include "src/data/random_humanml3d.h"
#include "src/model/precision.h"
#include "src/pipeline/text_to_motion.h"
#include "src/runtime/compute_throughput.h"
#include "src/stream/compute_bound.h"
#include "src/util/error.h"
#include "src/util/files.h"
#include "src/util/compute_settings.h"
#include "src/util/stopwatch.h"

namespace ms::cli {
namespace {

namespace fs = std::filesystem;

constexpr int kHumanMl3dTestMotions = 4384;  // HumanML3D's test.txt, mirrored motions included

int run_with(const config::Resolved& resolved, const cxxopts::ParseResult& args, const fs::path& scratch) {
  config::Config c = resolved.config;
  const int motions = args["motions"].as<int>();
  const int64_t repeats = args.count("repeats") ? args["repeats"].as<int64_t>() : c.eval.repeats;
  if (motions < c.eval.batch_size)
    throw UsageError(fmt::format("--motions must be at least eval.batch_size ({})", c.eval.batch_size));
  if (repeats < 1) throw UsageError("--repeats must be at least 1");
  c.eval.repeats = repeats;
  const c10::Device device = resolve_device(c.device);
  c.precision = model::usable_precision(c.precision, device);
  configure_command_threads(c.threads, c.threads, c.precision);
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
      eval::TextMotionEvaluator::create(c, dataset.statistics, tokens, scratch / "evaluator");
  evaluator.model->to(device);
  auto generator = pipeline::TextToMotion::untrained(c, device, captions);
  const double models_s = seconds_since(start);

  OperatorProfile profile(args["profile"].as<std::string>());
  start = std::chrono::steady_clock::now();
  const eval::ProtocolReport report = eval::evaluate_text_to_motion(c, *generator, evaluator, dataset, items);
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
      2.0 * stream::first_frame_macs(c, std::llround(text_tokens / n), motion_tokens, 0, *generator, motion_tokens);
  const model::TransformerOptions& mask = c.mask.backbone();
  const double gflops = runtime::matmul_gflops(2 * c.eval.batch_size * motion_tokens / mask.compression(), mask.width(),
                                              mask.ffn_width(), c.precision, device, runtime::Products::kInference);
  const double bound_s = flop_per_motion * static_cast<double>(generated) / (gflops * 1e9);
  // The rest of the protocol beside the evaluator is generation (the metrics' arithmetic
  // takes well under a second); the evaluator scores in float32 whatever the precision.
  const double evaluator_s = evaluator.embedding_seconds(), generation_s = protocol_s - evaluator_s;

  const nlohmann::json result = {{"config", resolved.source},
                                 {"precision", model::precision_name(c.precision)},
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
  print_and_save_json(result, args);
  return 0;
}

int run_bench_eval(int argc, char** argv) {
  cxxopts::Options options(argv[0],
                           "Times the whole text-to-motion protocol (eval t2m, generation included) on a random "
                           "test split of HumanML3D's size with paper-size models at random weights (--config "
                           "picks the sizes, default configs/humanml3d/paper.yaml with a CLIP-sized small text "
                           "encoder).");
  add_config_options(options);
  options.add_options()("motions", "Test motions", cxxopts::value<int>()->default_value(std::to_string(kHumanMl3dTestMotions)))(
      "repeats", "Repetitions (default: the config's eval.repeats); the report projects 20", cxxopts::value<int64_t>())(
      "json", "Also write the result as JSON to this file", cxxopts::value<std::string>())(
      "profile", "Also write LibTorch's operator profile of the protocol to this file",
      cxxopts::value<std::string>()->default_value(""));
  const auto args = parse_or_throw(options, argc, argv);
  // The random folder (about 0.5 GB at 4,384 motions) and the text artifacts go to a
  // scratch directory, removed afterwards.
  const ScratchDirectory scratch("motionstream_bench_eval");
  return run_with(load_benchmark_config(args, "run_dir=" + scratch.path().string()), args, scratch.path());
}

const CommandRegistration registration("bench eval",
                                       "Whole text-to-motion protocol at HumanML3D's test size (paper-size, random weights)",
                                       run_bench_eval);

}  // namespace
}  // namespace ms::cli
