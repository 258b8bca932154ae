// motionstream eval reconstruction / bench tokenizer.
#include <nlohmann/json.hpp>

#include <chrono>
#include <iostream>

#include "eval/evaluator.h"
#include "eval/reconstruction.h"
#include "src/cli/command_context.h"
#include "src/data/packed.h"
#include "src/runtime/model_factory.h"
#include "src/runtime/trained_run.h"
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
  const config::Config& c = context.config();
  const c10::Device& device = context.device();
  std::filesystem::path checkpoint;
  model::Tokenizer tokenizer = runtime::load_trained_tokenizer(c, device, &checkpoint);
  const data::MotionDataset dataset = data::load_dataset(c.data.root, c.data);
  const data::Normalizer normalizer = data::Normalizer(dataset.statistics).with_feat_bias(c.data.feat_bias);
  const std::string split = args["split"].as<std::string>();
  const auto items = data::training_items(dataset, split, c.data);
  const auto metrics = eval::reconstruction_metrics(tokenizer, dataset, normalizer, items, device);
  nlohmann::json report = {{"split", split}, {"checkpoint", checkpoint.string()}};
  for (const auto& [name, value] : metrics) report[name] = value;
  // FID of the round trip, when an evaluator is available (eval.evaluator or RUN_DIR/evaluator).
  try {
    eval::TextMotionEvaluator evaluator = eval::TextMotionEvaluator::load(c, device);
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

// Training throughput of the configured tokenizer on random windows (no dataset): the
// loss of `train tokenizer` (train::tokenizer_loss, double round when configured),
// backward and an AdamW step.
int run_bench_tokenizer(int argc, char** argv) {
  cxxopts::Options options(argv[0], "Tokenizer training throughput (frames/s) for a config.");
  add_config_options(options);
  options.add_options()("steps", "Timed steps (after one warm-up step)", cxxopts::value<int64_t>()->default_value("5"))
      ("json", "Also write the result as JSON to this file", cxxopts::value<std::string>());
  auto args = parse_or_throw(options, argc, argv);
  const int64_t steps = args["steps"].as<int64_t>();
  if (steps < 1) throw UsageError("--steps must be at least 1");
  const CommandContext context(args);
  const config::Config& c = context.config();
  const c10::Device& device = context.device();
  const train::TokenizerTrainingOptions& t = c.train.tokenizer;
  model::Tokenizer tokenizer(runtime::tokenizer_options(c));
  tokenizer->to(device);
  torch::optim::AdamW optimizer(tokenizer->parameters(),
                                torch::optim::AdamWOptions(t.lr).betas({t.betas[0], t.betas[1]}).weight_decay(t.weight_decay));
  const torch::Tensor batch = torch::randn({t.batch_size, t.window, motion::kFeatureDim}, device);
  const auto step = [&] {
    torch::Tensor loss = train::tokenizer_loss(tokenizer, batch, t).total;
    optimizer.zero_grad();
    loss.backward();
    tokenizer->quantizer->update_codebooks();
    optimizer.step();
    return loss.item<double>();  // waits for the device, so the clock is honest
  };
  step();
  const auto start = std::chrono::steady_clock::now();
  for (int64_t i = 0; i < steps; ++i) step();
  const double seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
  const double frames_per_s = static_cast<double>(steps * t.batch_size * t.window) / seconds;
  nlohmann::json report = {{"config", context.resolved().source},   {"device", device.str()},
                           {"threads", c.threads},        {"batch_size", t.batch_size},
                           {"window", t.window},          {"width", c.tokenizer.conv().width()},
                           {"steps", steps},              {"seconds_per_step", seconds / static_cast<double>(steps)},
                           {"frames_per_s", frames_per_s}};
  std::cout << report.dump(2) << "\n";
  if (args.count("json"))
    write_file_atomic(args["json"].as<std::string>(), [&](std::ostream& s) { s << report.dump(2) << "\n"; });
  return 0;
}

const CommandRegistration bench_registration("bench tokenizer", "Tokenizer training throughput (frames/s)",
                                             run_bench_tokenizer);
const CommandRegistration eval_registration("eval reconstruction", "Tokenizer round trip: MPJPE and feature error",
                                            run_eval_reconstruction);

}  // namespace
}  // namespace ms::cli
