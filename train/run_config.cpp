#include "train/run_config.h"

#include <algorithm>

#include "src/config/loader.h"
#include "src/util/error.h"

namespace ms::train {
namespace fs = std::filesystem;
namespace {

// The run's own keys, then each section's, in the order the resolved config lists them.
void declare(RunConfig& c, const OptionDeclarations& d) {
  d.add("run_dir", &c.run_dir, "Directory of this run: resolved config, logs, checkpoints, evaluations.");
  d.add("device", &c.device, "Compute device: auto (CUDA when available), cpu, cuda or cuda:N.",
        {{}, {}, {}, "auto|cpu|cuda(:[0-9]+)?", "auto, cpu, cuda or cuda:N"});
  d.add_choice("precision", &c.precision, model::kPrecisions,
               "Forward passes of training and inference: float32, or bfloat16 autocast (float32 weights, optimiser "
               "state, losses, softmax, layer norms and codebook distances); float32 where the device has no fast "
               "bfloat16.");
  d.add_choice("kernels", &c.kernels, kernels::kKernelChoices,
               "The hand-written CPU kernels: auto (where the build and the CPU support them), reference (LibTorch's "
               "operators only) or cpu (as auto; an error where they cannot run: a CPU without AVX-512 BF16, a build "
               "without oneDNN 2): docs/performance.md, "
               "\"CPU kernels\".");
  d.add("threads", &c.threads,
        "Intra-op CPU threads (and OpenBLAS's). More pay for paper-size models, hardly for the tiny ones: "
        "docs/performance.md, \"Threads\".",
        {{1}, {1024}});
  d.add("seed", &c.seed, "Seed of every random number generator of the run.", {{0}, {}});

  c.data.declare(d.section("data"));
  const OptionDeclarations tokenizer = d.section("tokenizer");
  c.tokenizer.declare(tokenizer);
  tokenizer.add("checkpoint", &c.tokenizer.checkpoint,
                "Tokenizer weights the later stages use; empty = RUN_DIR/tokenizer/checkpoints/best.pt.",
                {{}, {}, {}, "", "", true});
  c.mask.declare(d.section("mask"));
  c.residual.declare(d.section("residual"));
  c.length.declare(d.section("length"));
  c.generate.declare(d.section("generate"));
  c.evaluator.declare(d.section("evaluator"));
  c.eval.declare(d.section("eval"));
  c.text.declare(d.section("text"));

  const OptionDeclarations train = d.section("train");
  c.train.tokenizer.declare(train.section("tokenizer"));
  c.train.mask.declare(train.section("mask"), "mask");
  c.train.residual.declare(train.section("residual"), "residual");
  c.train.length.declare(train.section("length"), "length");
  c.train.evaluator.declare(train.section("evaluator"), "evaluator");
  c.distributed.declare(d.section("distributed"));
  d.section("log").add("tensorboard", &c.log.tensorboard,
                       "Also write TensorBoard event files (RUN_DIR/<stage>/tensorboard) beside metrics.jsonl.");
}

// What one key's range cannot say: relations between keys. Messages name the keys.
void check_relations(const RunConfig& c, const std::string& source) {
  const auto fail = [&](const std::string& message) { throw UsageError(source + ": " + message); };
  if (c.data.min_frames > c.data.max_frames)
    fail("data.min_frames (" + std::to_string(c.data.min_frames) + ") is larger than data.max_frames (" +
         std::to_string(c.data.max_frames) + ")");
  const int64_t per_token = c.tokenizer.frames_per_token();
  if (c.train.tokenizer.window % per_token != 0 || c.train.tokenizer.window < 2 * per_token)
    fail("train.tokenizer.window (" + std::to_string(c.train.tokenizer.window) +
         ") must be a multiple of the tokenizer's frames per token (tokenizer.stride^down_t = " +
         std::to_string(per_token) + ") and hold at least 2 tokens");
  if (c.data.max_frames < 2 * per_token)
    fail("data.max_frames (" + std::to_string(c.data.max_frames) + ") holds fewer than 2 tokens of " +
         std::to_string(per_token) + " frames");
  for (const auto& [name, t] : {std::pair{"mask", c.mask.backbone()}, std::pair{"residual", c.residual.backbone()}}) {
    const std::string key(name);
    if (t.width() % t.heads() != 0)
      fail(key + ".heads (" + std::to_string(t.heads()) + ") does not divide " + key + ".width (" +
           std::to_string(t.width()) + ")");
    if (c.generate.memory_tokens % t.compression() != 0)
      fail("generate.memory_tokens (" + std::to_string(c.generate.memory_tokens) + ") is not a multiple of " + key +
           ".compression (" + std::to_string(t.compression()) + ")");
  }
  if (c.eval.reference_min_frames > c.eval.reference_max_frames)
    fail("eval.reference_min_frames (" + std::to_string(c.eval.reference_min_frames) +
         ") exceeds eval.reference_max_frames (" + std::to_string(c.eval.reference_max_frames) + ")");
  if (c.text.width % c.text.heads != 0)
    fail("text.heads (" + std::to_string(c.text.heads) + ") does not divide text.width (" +
         std::to_string(c.text.width) + ")");
  for (const auto& [name, stage] :
       std::vector<std::pair<std::string, const TrainerOptions*>>{{"tokenizer", &c.train.tokenizer},
                                                                  {"mask", &c.train.mask},
                                                                  {"residual", &c.train.residual},
                                                                  {"length", &c.train.length},
                                                                  {"evaluator", &c.train.evaluator}}) {
    const std::vector<int64_t>& m = stage->lr_milestones;
    for (size_t i = 0; i < m.size(); ++i)
      if (m[i] < 1 || (i > 0 && m[i] <= m[i - 1]))
        fail("train." + name + ".lr_milestones must be positive and strictly increasing");
  }
}

// Reads `file` and `overrides` into `c` through `schema`, checks them and fills in what
// follows from them. Returns the source's name.
std::string read_run_config(RunConfig& c, config::Schema& schema, const fs::path& file,
                            const std::vector<std::string>& overrides, bool check_paths) {
  declare(c, OptionDeclarations(schema));
  const std::string source = config::read_config(schema, file, overrides, check_paths);
  check_relations(c, source);
  // The official loader keeps sources a little longer than the model window.
  c.data.max_source_frames = std::max(c.data.max_source_frames, c.data.max_frames);
  return source;
}

}  // namespace

ResolvedConfig load_config(const fs::path& file, const std::vector<std::string>& overrides) {
  ResolvedConfig r;
  config::Schema schema;
  r.source = read_run_config(r.config, schema, file, overrides, true);
  r.yaml = "# motionstream resolved config (from " + r.source + ")\n" + schema.to_yaml();
  return r;
}

std::string resolved_assignments(const fs::path& file, const std::vector<std::string>& overrides) {
  RunConfig c;
  config::Schema schema;
  read_run_config(c, schema, file, overrides, false);
  return schema.to_assignments();
}

std::string describe_config_keys() {
  RunConfig c;
  config::Schema schema;
  declare(c, OptionDeclarations(schema));
  return schema.describe();
}

runtime::RunModelOptions run_models(const RunConfig& c) {
  runtime::RunModelOptions m;
  m.run_dir = c.run_dir;
  m.tokenizer_checkpoint = c.tokenizer.checkpoint;
  m.tokenizer = c.tokenizer;
  m.text = c.text;
  m.mask = c.mask;
  m.residual = c.residual;
  m.length = c.length;
  m.max_frames = c.data.max_frames;
  m.memory_tokens = c.generate.memory_tokens;
  return m;
}

pipeline::TextToMotionOptions text_to_motion_options(const RunConfig& c) {
  pipeline::TextToMotionOptions o;
  o.models = run_models(c);
  o.generate = c.generate;
  o.precision = c.precision;
  o.fps = c.data.fps;
  return o;
}

eval::EvaluationOptions evaluation_options(const RunConfig& c) {
  eval::EvaluationOptions o;
  o.protocol = c.eval;
  o.data = c.data;
  o.seed = c.seed;
  return o;
}

fs::path evaluator_location(const RunConfig& c) {
  return c.eval.evaluator.empty() ? fs::path(c.run_dir) / "evaluator" : fs::path(c.eval.evaluator);
}

}  // namespace ms::train
