#include "train/run_config.h"

#include <algorithm>
#include <fstream>
#include <set>
#include <sstream>

#include "src/config/loader.h"
#include "src/config/schema.h"
#include "src/util/error.h"
#include "tests/test_support.h"

namespace ms::config {
namespace {

namespace fs = std::filesystem;

void write(const fs::path& path, const std::string& text) { std::ofstream(path) << text; }

// The UsageError message of loading `file` with `overrides` ("" if none was thrown).
std::string error_of(const fs::path& file, const std::vector<std::string>& overrides = {}) {
  try {
    train::load_config(file, overrides);
  } catch (const UsageError& e) {
    return e.what();
  }
  return "";
}

TEST(Config, BuiltInDefaultsArePaperValues) {
  train::RunConfig c;
  EXPECT_EQ(c.device, "auto");
  EXPECT_EQ(c.threads, 1);
  EXPECT_EQ(c.train.tokenizer.batch_size, 256);
  EXPECT_DOUBLE_EQ(c.train.tokenizer.lr, 2e-4);
  EXPECT_EQ(c.data.min_frames, 40);
  EXPECT_EQ(c.data.max_frames, 196);
  // Paper §4.1.3: 1,500 / 150 / 200 epochs of HumanML3D's 23,384 training motions at batch 256.
  EXPECT_EQ(c.train.tokenizer.steps, 1500 * 92);
  EXPECT_EQ(c.train.mask.steps, 150 * 92);
  EXPECT_EQ(c.train.residual.steps, 200 * 92);
  EXPECT_EQ(c.train.mask.batch_size, 256);
  EXPECT_EQ(c.train.residual.batch_size, 256);
  // Paper §3.2: tokens compressed before the mask transformer only.
  EXPECT_EQ(c.mask.backbone().compression(), 2);
  EXPECT_EQ(c.residual.backbone().compression(), 1);
  // MoMask's code where the paper is silent.
  EXPECT_DOUBLE_EQ(c.data.feat_bias, 5.0);
  EXPECT_DOUBLE_EQ(c.tokenizer.conv().dropout(), 0.2);
  EXPECT_EQ(c.train.tokenizer.lr_milestones, (std::vector<int64_t>{150000, 250000}));
  EXPECT_EQ(c.train.tokenizer.warmup_steps, 2000);
}

TEST(Config, PaperFileStatesTheBuiltInDefaults) {
  // Every value configs/humanml3d/paper.yaml writes is the built-in default, but for
  // what only a real run has: the data and model files, the run directory, the CLIP
  // encoder, how often to checkpoint, and the FlowMDM jerk constant of real HumanML3D.
  train::ResolvedConfig paper = train::load_config(ms::test::source_dir() / "configs/humanml3d/paper.yaml", {});
  test::ScratchDir dir("empty_config");
  { std::ofstream(dir / "empty.yaml") << "{}\n"; }
  train::ResolvedConfig built_in = train::load_config(dir / "empty.yaml", {});
  const std::set<std::string> differ_on_purpose = {"run_dir", "data.root", "text.encoder", "text.clip_weights",
                                                   "text.merges", "text.cache", "eval.gt_jerk"};
  int compared = 0;
  std::istringstream keys(train::describe_config_keys());
  for (std::string line; std::getline(keys, line);) {
    const std::string key = line.substr(0, line.find(' '));
    if (key.empty() || differ_on_purpose.count(key) || key.find("checkpoint_every") != std::string::npos) continue;
    EXPECT_EQ(get_value(paper.yaml, key), get_value(built_in.yaml, key)) << key;
    ++compared;
  }
  EXPECT_GT(compared, 80);
}

TEST(Config, EmbeddedTinyConfigIsTheDefaultAndMatchesTheFile) {
  train::ResolvedConfig embedded = train::load_config("", {});
  train::ResolvedConfig file = train::load_config(ms::test::source_dir() / "configs/tiny.yaml", {});
  EXPECT_EQ(embedded.config.run_dir, "runs/tiny");
  EXPECT_EQ(embedded.config.device, "cpu");
  EXPECT_EQ(embedded.config.train.tokenizer.steps, 1500);
  EXPECT_EQ(embedded.config.train.tokenizer.batch_size, 32);
  // Same values: only the "from ..." header line differs.
  EXPECT_EQ(embedded.yaml.substr(embedded.yaml.find('\n')), file.yaml.substr(file.yaml.find('\n')));
}

TEST(Config, EveryShippedConfigLoads) {
  int count = 0;
  for (const auto& entry : fs::recursive_directory_iterator(ms::test::source_dir() / "configs")) {
    if (entry.path().extension() != ".yaml") continue;
    EXPECT_EQ(error_of(entry.path()), "") << entry.path();
    ++count;
  }
  EXPECT_GE(count, 3);
  train::ResolvedConfig babel = train::load_config(ms::test::source_dir() / "configs/babel/paper.yaml", {});
  EXPECT_DOUBLE_EQ(babel.config.data.fps, 30.0);                  // its own value
  EXPECT_EQ(babel.config.train.tokenizer.batch_size, 256);         // from its base
}

TEST(Config, LayersApplyInOrderDefaultsBaseFileOverrides) {
  test::ScratchDir dir("config");
  fs::create_directories(dir / "sub");
  write(dir / "base.yaml", "seed: 7\nthreads: 2\ntrain:\n  mask:\n    steps: 10\n");
  write(dir / "sub/run.yaml", "base: ../base.yaml\nthreads: 3\n");
  train::ResolvedConfig r = train::load_config(dir / "sub/run.yaml", {"train.mask.steps=99", "data.root=elsewhere"});
  EXPECT_EQ(r.config.seed, 7);                    // base
  EXPECT_EQ(r.config.threads, 3);                 // file over base
  EXPECT_EQ(r.config.train.mask.steps, 99);       // --set over both
  EXPECT_EQ(r.config.data.root, "elsewhere");
  EXPECT_EQ(r.config.train.tokenizer.steps, train::TokenizerTrainingOptions().steps);  // default untouched
}

TEST(Config, ResolvedYamlReloadsToTheSameConfig) {
  test::ScratchDir dir("config");
  train::ResolvedConfig first = train::load_config("", {"train.mask.lr=0.00031"});
  write_resolved(first.yaml, dir.path());
  train::ResolvedConfig again = train::load_config(dir / "config.yaml", {});
  EXPECT_DOUBLE_EQ(again.config.train.mask.lr, 0.00031);
  EXPECT_EQ(first.yaml.substr(first.yaml.find('\n')), again.yaml.substr(again.yaml.find('\n')));
  EXPECT_NE(first.yaml.find("# Peak learning rate"), std::string::npos);  // help travels with it
}

TEST(Config, UnknownKeyNamesFileLineAndClosestKey) {
  test::ScratchDir dir("config");
  write(dir / "typo.yaml", "seed: 1\ntrain:\n  tokenizr:\n    steps: 5\n");
  std::string e = error_of(dir / "typo.yaml");
  EXPECT_NE(e.find("typo.yaml:3"), std::string::npos) << e;
  EXPECT_NE(e.find("unknown key 'train.tokenizr'"), std::string::npos) << e;
  EXPECT_NE(e.find("did you mean 'train.tokenizer'"), std::string::npos) << e;
  e = error_of("", {"train.mask.step=3"});
  EXPECT_NE(e.find("--set train.mask.step=3"), std::string::npos) << e;
  EXPECT_NE(e.find("did you mean 'train.mask.steps'"), std::string::npos) << e;
}

TEST(Config, WrongTypeAndRangeAreRejectedWithExpectation) {
  test::ScratchDir dir("config");
  write(dir / "type.yaml", "threads: two\n");
  std::string e = error_of(dir / "type.yaml");
  EXPECT_NE(e.find("type.yaml:1"), std::string::npos) << e;
  EXPECT_NE(e.find("'threads' expects an integer, got 'two'"), std::string::npos) << e;
  e = error_of("", {"threads=0"});
  EXPECT_NE(e.find("'threads' must be in [1, 1024], got 0"), std::string::npos) << e;
  e = error_of("", {"device=gpu"});
  EXPECT_NE(e.find("must be auto, cpu, cuda or cuda:N"), std::string::npos) << e;
  e = error_of("", {"data.on_bad_clip=ignore"});
  EXPECT_NE(e.find("must be one of fail | skip"), std::string::npos) << e;
  e = error_of("", {"train=3"});
  EXPECT_NE(e.find("is a section"), std::string::npos) << e;
  write(dir / "section.yaml", "data: 5\n");
  EXPECT_NE(error_of(dir / "section.yaml").find("'data' is a section and expects a map"), std::string::npos);
  e = error_of("", {"data.min_frames=300"});
  EXPECT_NE(e.find("data.min_frames (300) is larger than data.max_frames (196)"), std::string::npos) << e;
  EXPECT_EQ(error_of("", {"device=cuda:1", "threads=4", "train.mask.lr=1e-3"}), "");
}

TEST(Config, MissingFilesAndBadYamlAreNamed) {
  test::ScratchDir dir("config");
  EXPECT_NE(error_of(dir / "nope.yaml").find("nope.yaml: config file not found"), std::string::npos);
  write(dir / "child.yaml", "\nbase: missing_base.yaml\n");
  std::string e = error_of(dir / "child.yaml");
  EXPECT_NE(e.find("child.yaml:2"), std::string::npos) << e;
  EXPECT_NE(e.find("missing_base.yaml' not found"), std::string::npos) << e;
  write(dir / "broken.yaml", "seed: 1\ndata: [1, 2\n");
  e = error_of(dir / "broken.yaml");
  EXPECT_NE(e.find("broken.yaml:"), std::string::npos) << e;
  EXPECT_NE(e.find("invalid YAML"), std::string::npos) << e;
  write(dir / "a.yaml", "base: b.yaml\n");
  write(dir / "b.yaml", "base: a.yaml\n");
  EXPECT_NE(error_of(dir / "a.yaml").find("cycle"), std::string::npos);
}

TEST(Config, DefaultsAreTheOptionsStructsOwn) {
  // One source: the config's defaults are the initial values of each layer's Options.
  const train::RunConfig c;
  EXPECT_DOUBLE_EQ(c.tokenizer.quantizer().ema_decay(), model::ResidualVQOptions().ema_decay());
  EXPECT_EQ(c.tokenizer.conv().width(), model::MotionConvOptions().width());
  EXPECT_DOUBLE_EQ(c.train.mask.grad_clip, train::TrainerOptions().grad_clip);
  EXPECT_DOUBLE_EQ(c.mask.condition_drop(), 0.1);
  EXPECT_DOUBLE_EQ(c.residual.condition_drop(), 0.2);
  EXPECT_EQ(c.train.length.steps, train::LengthTrainingOptions().steps);
  EXPECT_EQ(c.eval.repeats, eval::ProtocolOptions().repeats);
  // And a resolved file sets the Options fields themselves.
  const train::RunConfig tiny = train::load_config("", {"tokenizer.codebook_mode=loss", "mask.condition=adaln_zero"}).config;
  EXPECT_EQ(tiny.tokenizer.quantizer().codebook_mode(), model::CodebookMode::kLoss);
  EXPECT_EQ(tiny.mask.backbone().condition(), model::ConditionMode::kAdaLnZero);
  EXPECT_EQ(tiny.tokenizer.quantizer().codebook_size(), 256);
  EXPECT_NE(error_of("", {"mask.condition=film"}).find("must be one of cross_attention | in_context | adaln_zero"),
            std::string::npos);
}

TEST(Config, EnumKeysReadAndWriteTheirNames) {
  EXPECT_EQ(train::load_config("", {"tokenizer.codebook_mode=ema"}).config.tokenizer.quantizer().codebook_mode(), model::CodebookMode::kEma);
  const train::ResolvedConfig loss = train::load_config("", {"tokenizer.codebook_mode=loss"});
  EXPECT_EQ(loss.config.tokenizer.quantizer().codebook_mode(), model::CodebookMode::kLoss);
  EXPECT_NE(loss.yaml.find("codebook_mode: loss\n"), std::string::npos);
  EXPECT_NE(error_of("", {"tokenizer.codebook_mode=EMA"}).find("must be one of ema | loss, got 'EMA'"), std::string::npos);
}

TEST(Config, KeysAreListedAsTheyWouldBeWritten) {
  const std::string keys = train::describe_config_keys();
  EXPECT_NE(keys.find("tokenizer.ema_decay  (a number, default 0.99)"), std::string::npos) << keys;
  EXPECT_NE(keys.find("train.tokenizer.lr  (a number, default 0.0002)"), std::string::npos);
  EXPECT_NE(keys.find("(a list of integers, default [])"), std::string::npos);
  EXPECT_NE(keys.find("tokenizer.codebook_mode  (one of ema | loss, default ema)"), std::string::npos);
  EXPECT_EQ(keys.find("0.98999"), std::string::npos);
  EXPECT_NE(keys.find("data.fps  (a number, default 20.0)"), std::string::npos);  // not 2e+01
  EXPECT_NE(keys.find("data.feat_bias  (a number, default 5.0)"), std::string::npos);
  // The resolved YAML writes numbers the same way, and reads back to the same values.
  const train::ResolvedConfig r = train::load_config("", {"train.mask.lr=0.0003", "generate.top_k_fraction=0.15"});
  EXPECT_NE(r.yaml.find("top_k_fraction: 0.15\n"), std::string::npos);
}

TEST(Config, RelationsBetweenKeysAreCheckedWithTheKeysNamed) {
  // stride 3: 9 frames per token, and 64 frames are not whole tokens.
  EXPECT_NE(error_of("", {"tokenizer.stride=3"}).find("train.tokenizer.window (64) must be a multiple of"),
            std::string::npos) << error_of("", {"tokenizer.stride=3"});
  EXPECT_EQ(error_of("", {"tokenizer.stride=3", "train.tokenizer.window=63"}), "");
  EXPECT_NE(error_of("", {"mask.heads=3"}).find("mask.heads (3) does not divide mask.width (128)"), std::string::npos);
  EXPECT_NE(error_of("", {"generate.memory_tokens=7"}).find("generate.memory_tokens (7) is not a multiple of mask.compression"),
            std::string::npos);
  EXPECT_NE(error_of("", {"train.mask.lr_milestones=[100, 50]"}).find("train.mask.lr_milestones"), std::string::npos);
  EXPECT_NE(error_of("", {"data.min_frames=300"}).find("data.min_frames (300) is larger than data.max_frames"),
            std::string::npos);
}

TEST(ConfigSchema, AComponentDeclaresItsKeysIntoASection) {
  // The tokenizer's Options, declared alone: its keys under the section it is given, its
  // initial values the defaults, a --set reaching its own fields.
  model::TokenizerOptions tokenizer;
  Schema s;
  tokenizer.declare(OptionDeclarations(s).section("vq"));
  const std::vector<std::string> keys = s.keys();
  EXPECT_EQ(keys.front(), "vq.width");
  EXPECT_NE(std::find(keys.begin(), keys.end(), "vq.code_mask_fraction"), keys.end());
  EXPECT_EQ(std::find(keys.begin(), keys.end(), "vq.input_dim"), keys.end());  // not configurable
  EXPECT_NE(s.describe().find("vq.stride  (an integer, default 2)"), std::string::npos) << s.describe();
  s.apply_override("vq.stride=4");
  s.apply_override("vq.codebook_mode=loss");
  EXPECT_EQ(tokenizer.conv().stride(), 4);
  EXPECT_EQ(tokenizer.quantizer().codebook_mode(), model::CodebookMode::kLoss);
  try {
    s.apply_override("vq.stride=5");
    ADD_FAILURE() << "stride 5 accepted";
  } catch (const UsageError& e) {
    EXPECT_NE(std::string(e.what()).find("'vq.stride' must be in [2, 4], got 5"), std::string::npos) << e.what();
  }
  // Declaring a key twice is a programming error, caught at once.
  EXPECT_THROW(tokenizer.declare(OptionDeclarations(s).section("vq")), std::logic_error);
}

TEST(ConfigSchema, ExistingPathConstraintIsCheckedAfterAllLayers) {
  std::string path;
  Schema s;
  s.add<std::string>("weights", &path, "A file.", {{}, {}, {}, "", "", true});
  s.apply_override("weights=/definitely/not/here.pt");
  try {
    s.validate_final();
    ADD_FAILURE() << "missing path accepted";
  } catch (const UsageError& e) {
    EXPECT_NE(std::string(e.what()).find("'weights' names '/definitely/not/here.pt', which does not exist"),
              std::string::npos) << e.what();
  }
  s.apply_override(std::string("weights=") + ms::test::source_dir().string());
  EXPECT_NO_THROW(s.validate_final());
}

TEST(ConfigSchema, EditDistance) {
  EXPECT_EQ(edit_distance("kitten", "sitting"), 3u);
  EXPECT_EQ(edit_distance("", "abc"), 3u);
  EXPECT_EQ(edit_distance("same", "same"), 0u);
}

TEST(ConfigCli, PrintsResolvedConfigAndFailsWithExitCode2) {
  auto ok = test::run_cli("config --set seed=42 --get seed");
  EXPECT_EQ(ok.exit_code, 0) << ok.output;
  EXPECT_EQ(ok.output, "42\n");
  auto full = test::run_cli("config --run-dir /tmp/x");
  EXPECT_EQ(full.exit_code, 0);
  EXPECT_NE(full.output.find("run_dir: /tmp/x"), std::string::npos) << full.output;
  auto bad = test::run_cli("config --set threads=abc");
  EXPECT_EQ(bad.exit_code, 2);
  EXPECT_NE(bad.output.find("'threads' expects an integer"), std::string::npos) << bad.output;
  auto keys = test::run_cli("config --keys");
  EXPECT_NE(keys.output.find("train.evaluator.checkpoint_every"), std::string::npos);
  EXPECT_EQ(test::run_cli("no-such-command").exit_code, 2);
  EXPECT_EQ(test::run_cli("config --bogus").exit_code, 2);
}

}  // namespace
}  // namespace ms::config
