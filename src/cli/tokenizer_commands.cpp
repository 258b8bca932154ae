// motionstream eval reconstruction.
#include <nlohmann/json.hpp>

#include <chrono>
#include <iostream>

#include "eval/evaluator.h"
#include "eval/reconstruction.h"
#include "src/cli/command_context.h"
#include "src/data/packed.h"
#include "src/runtime/model_factory.h"
#include "src/runtime/trained_run.h"
#include "src/util/build_commit.h"
#include "src/util/error.h"
#include "src/util/files.h"
#include "train/tokenizer_stage.h"

namespace ms::cli {
namespace {

int run_eval_reconstruction(int argc, char** argv) {
  cxxopts::Options options(argv[0], "Tokenizer round trip on the test split: MPJPE (mm), feature L1 and, with an evaluator, FID.");
  add_config_options(options);
  options.add_options()("split", "Split to evaluate", cxxopts::value<std::string>()->default_value("test"))
      ("checkpoint", "Checkpoint (default: RUN_DIR/tokenizer/checkpoints/best.pt, else the newest)",
       cxxopts::value<std::string>());
  auto args = parse_or_throw(options, argc, argv);
  std::vector<std::string> chosen;
  if (args.count("checkpoint")) chosen.push_back("tokenizer.checkpoint=" + args["checkpoint"].as<std::string>());
  const CommandContext context(args, chosen);
  const train::RunConfig& c = context.config();
  const c10::Device& device = context.device();
  std::filesystem::path checkpoint;
  model::Tokenizer tokenizer = runtime::load_trained_tokenizer(train::run_models(c), device, &checkpoint);
  const data::MotionDataset dataset = data::load_dataset(c.data.root, c.data);
  const data::Normalizer normalizer = data::Normalizer(dataset.statistics).with_feat_bias(c.data.feat_bias);
  const std::string split = args["split"].as<std::string>();
  const auto items = data::training_items(dataset, split, c.data);
  const auto metrics = eval::reconstruction_metrics(tokenizer, dataset, normalizer, items, device);
  nlohmann::json report = {{"split", split}, {"checkpoint", checkpoint.string()}, {"commit", build_commit()}};
  for (const auto& [name, value] : metrics) report[name] = value;
  // FID of the round trip, when an evaluator is available (eval.evaluator or RUN_DIR/evaluator).
  try {
    eval::TextMotionEvaluator evaluator = eval::TextMotionEvaluator::load(train::evaluator_location(c), c.data.max_frames, device);
    report["fid"] = eval::round_trip_fid(tokenizer, evaluator, dataset, normalizer, items, c.data.max_frames, device);
  } catch (const UsageError& e) {
    report["fid"] = nullptr;
    std::cerr << "no FID: " << e.what() << "\n";
  }
  const auto out = std::filesystem::path(c.run_dir) / "eval" / "reconstruction.json";
  write_file_atomic(out, [&](std::ostream& s) { s << report.dump(2) << "\n"; });
  std::cout << report.dump(2) << "\nwritten to " << out.string() << "\n";
  return 0;
}

const CommandRegistration eval_registration("eval reconstruction", "Tokenizer round trip: MPJPE and feature error",
                                            run_eval_reconstruction);

}  // namespace
}  // namespace ms::cli
