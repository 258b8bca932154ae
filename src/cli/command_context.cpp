#include "src/cli/command_context.h"

#include <filesystem>

#include "src/cli/process_policy.h"
#include "src/kernels/kernel_choice.h"
#include "src/model/nn/precision.h"
#include "src/pipeline/text_to_motion.h"
#include "src/util/error.h"
#include "src/util/compute_settings.h"

namespace ms::cli {

void add_config_options(cxxopts::Options& options) {
  options.add_options("config")
      ("c,config", "Config file (default: the embedded configs/tiny.yaml)", cxxopts::value<std::string>())
      ("set", "Override one key: --set section.key=value (repeatable)", cxxopts::value<std::vector<std::string>>())
      ("run-dir", "Run directory (same as --set run_dir=DIR)", cxxopts::value<std::string>());
}

train::ResolvedConfig load_config(const cxxopts::ParseResult& args, const std::vector<std::string>& extra) {
  std::vector<std::string> overrides;
  if (args.count("set")) overrides = args["set"].as<std::vector<std::string>>();
  if (args.count("run-dir")) overrides.push_back("run_dir=" + args["run-dir"].as<std::string>());
  overrides.insert(overrides.end(), extra.begin(), extra.end());
  const std::string file = args.count("config") ? args["config"].as<std::string>() : "";
  return train::load_config(file, overrides);
}

train::ResolvedConfig load_benchmark_config(const cxxopts::ParseResult& args, const std::string& scratch_run) {
  if (args.count("config")) return load_config(args, {scratch_run});
  const std::filesystem::path paper = "configs/humanml3d/paper.yaml";
  if (!std::filesystem::exists(paper))
    throw UsageError(paper.string() + " not found: run from the repository root or pass --config");
  // Frozen, as CLIP is: both transformers then share one encoder and one pass over each
  // caption (its weight file goes to the benchmark's scratch run directory).
  std::vector<std::string> sets = {"text.encoder=small", "text.merges=",       "text.clip_weights=",
                                   "text.width=512",     "text.layers=12",     "text.heads=8",
                                   "text.embed_dim=512", "text.trainable=false", "device=cpu"};
  if (args.count("set"))
    for (const auto& s : args["set"].as<std::vector<std::string>>()) sets.push_back(s);
  sets.push_back(scratch_run);
  return train::load_config(paper, sets);
}

void configure_process(train::RunConfig& c, const c10::Device& device, int64_t blas_threads) {
  c.precision = model::usable_precision(c.precision, device);
  configure_command_threads(c.threads, blas_threads, c.precision);
  kernels::use_kernels(c.kernels);
}

CommandContext::CommandContext(const cxxopts::ParseResult& args, const std::vector<std::string>& extra)
    : resolved_(load_config(args, extra)), device_(resolve_device(resolved_.config.device)) {
  configure_process(resolved_.config, device_, resolved_.config.threads);
  seed_everything(resolved_.config.seed);
}

void add_random_weights_option(cxxopts::Options& options) {
  options.add_options()("random-weights",
                        "Every model at random weights of the config's sizes (latency checks; the motion is noise)");
}

GeneratorContext::GeneratorContext(const cxxopts::ParseResult& args) {
  std::vector<std::string> extra;
  const bool random = args.count("random-weights") > 0;
  if (random) {
    scratch_.emplace("motionstream_random_weights");
    extra.push_back("run_dir=" + scratch_->path().string());
  }
  context_.emplace(args, extra);
  const pipeline::TextToMotionOptions options = train::text_to_motion_options(config());
  generator_ = random ? pipeline::TextToMotion::untrained(options, context_->device(), {"a person walks forward"})
                      : std::make_unique<pipeline::TextToMotion>(options, context_->device());
}

GeneratorContext::~GeneratorContext() = default;

}  // namespace ms::cli
