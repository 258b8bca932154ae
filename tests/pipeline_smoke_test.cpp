// End-to-end smoke run of everything built so far, through the CLI, on a small
// synthetic dataset, in stages that run in order in one process (one ctest test,
// label `integration`); a stage is skipped when an earlier one failed:
//   Data           synth -> data check -> data pack
//   Tokenizer      train tokenizer (from the packed file) -> resume
//   Reconstruction eval reconstruction, bench train (tokenizer)
//   Transformers   train mask / residual / length on its tokens (composition sequences included)
//   Generate       generate, fixed and estimated lengths
//   Evaluator      train evaluator, reconstruction FID
//   Protocols      eval t2m, eval composition
//   Stream         stream (and its errors)
//   Downsampling   the same path with 2 frames per token instead of 4
//   Serve          serve: an instruction over HTTP, its motion downloaded, SIGTERM
//                  (skipped in a build without the studio: MS_STUDIO, cpp-httplib)
// Users rely on it as the CPU smoke training of the framework.
#include <nlohmann/json.hpp>

#include <cmath>
#include <fstream>
#include <iterator>
#include <memory>
#include <tuple>

#include "src/util/files.h"
#include "src/util/npy.h"

#include "tests/browser_check.h"
#include "tests/test_support.h"

namespace ms {
namespace {

// The metrics.jsonl lines of one split ("train" or "val"), in order.
std::vector<nlohmann::json> read_lines(const std::filesystem::path& path, const std::string& split) {
  std::vector<nlohmann::json> lines;
  std::ifstream in(path);
  for (std::string line; std::getline(in, line);) {
    auto json = nlohmann::json::parse(line);
    if (json["split"] == split) lines.push_back(json);
  }
  return lines;
}

nlohmann::json read_json(const std::filesystem::path& path) {
  std::ifstream in(path);
  return nlohmann::json::parse(in);
}

class PipelineSmoke : public ::testing::Test {
 protected:
  static void SetUpTestSuite() { dir_ = std::make_unique<test::ScratchDir>("smoke"); }
  static void TearDownTestSuite() { dir_.reset(); }
  // Each stage runs on what the earlier ones wrote: after a failure the later stages
  // would only fail again for the same reason, so they are skipped (and reported as
  // skipped); when every stage passes, none is.
  void SetUp() override {
    if (broken_) GTEST_SKIP() << "an earlier stage failed";
  }
  void TearDown() override { broken_ = broken_ || HasFailure(); }

  static const test::ScratchDir& dir() { return *dir_; }
  static std::string data() { return (*dir_ / "synthetic").string(); }
  static std::string packed() { return (*dir_ / "synthetic.h5").string(); }
  static std::string run() { return (*dir_ / "run").string(); }
  // The options every transformer-side command of the run shares.
  static std::string stages() {
    return "--run-dir " + run() + " --set data.root=" + packed() + " --set data.sequences=" + data() + "/sequences";
  }
  static std::string generate() { return "generate " + stages() + " --text 'a person walks forward' --seed 5"; }

 private:
  static std::unique_ptr<test::ScratchDir> dir_;
  static bool broken_;
};
std::unique_ptr<test::ScratchDir> PipelineSmoke::dir_;
bool PipelineSmoke::broken_ = false;

TEST_F(PipelineSmoke, Data) {
  auto synth = test::run_cli("synth --out " + data() + " --clips 120 --sequences 6 --seed 3");
  ASSERT_EQ(synth.exit_code, 0) << synth.output;
  auto check = test::run_cli("data check --root " + data());
  ASSERT_EQ(check.exit_code, 0) << check.output;
  auto pack = test::run_cli("data pack --root " + data() + " --out " + packed());
  ASSERT_EQ(pack.exit_code, 0) << pack.output;
}

TEST_F(PipelineSmoke, Tokenizer) {
  // Validation at step 1 (next to untrained) and at the end, on the val split.
  const std::string common = "--run-dir " + run() + " --set data.root=" + packed() +
                             " --set train.tokenizer.log_every=10"
                             " --set train.tokenizer.checkpoint_every=60 --set train.tokenizer.warmup_steps=10";
  auto first = test::run_cli("train tokenizer " + common + " --set train.tokenizer.steps=1 --set train.tokenizer.validate_every=1");
  ASSERT_EQ(first.exit_code, 0) << first.output;
  const auto untrained = read_lines(run() + "/tokenizer/metrics.jsonl", "val").at(0);
  // The same run continued to step 120 (resume from the step-1 checkpoint).
  auto train = test::run_cli("train tokenizer --resume " + common + " --set train.tokenizer.steps=120 --set train.tokenizer.validate_every=60");
  ASSERT_EQ(train.exit_code, 0) << train.output;
  const auto trained = read_lines(run() + "/tokenizer/metrics.jsonl", "val").back();
  EXPECT_EQ(trained["step"], 120);
  EXPECT_LT(trained["mpjpe_mm"].get<double>(), 0.6 * untrained["mpjpe_mm"].get<double>());
  EXPECT_LT(trained["feature_l1"].get<double>(), 0.8 * untrained["feature_l1"].get<double>());
  // Every RVQ layer is in use: perplexity well above 1 in the last train line.
  const auto last_train = read_lines(run() + "/tokenizer/metrics.jsonl", "train").back();
  for (int k = 0; k < 6; ++k) EXPECT_GT(last_train["perplexity_" + std::to_string(k)].get<double>(), 4.0) << k;
  EXPECT_TRUE(std::filesystem::exists(run() + "/tokenizer/config.yaml"));
}

TEST_F(PipelineSmoke, Reconstruction) {
  const auto untrained = read_lines(run() + "/tokenizer/metrics.jsonl", "val").at(0);
  auto eval = test::run_cli("eval reconstruction --run-dir " + run() + " --set data.root=" + packed());
  ASSERT_EQ(eval.exit_code, 0) << eval.output;
  std::ifstream report_file(run() + "/eval/reconstruction.json");
  const auto report = nlohmann::json::parse(report_file);
  EXPECT_EQ(report["split"], "test");
  EXPECT_GT(report["clips"].get<double>(), 5);
  // The test split after 120 steps: 0.38-0.64 of the untrained error over 12 runs (6
  // seeds, with LibTorch's AdamW and with FusedAdamW, whose roundings differ by one ulp and
  // so send the codebooks' assignments elsewhere); an untrained tokenizer stays near 1.
  EXPECT_LT(report["mpjpe_mm"].get<double>(), 0.75 * untrained["mpjpe_mm"].get<double>());
  EXPECT_LT(report["root_relative_mpjpe_mm"].get<double>(), report["mpjpe_mm"].get<double>());
  EXPECT_GT(report["join_root_relative_mpjpe_mm"].get<double>(), 0.0);

  auto bench = test::run_cli("bench train --stage tokenizer --steps 2 --warmup 1 --set data.root=" + packed() +
                             " --set train.tokenizer.batch_size=2 --json " + (dir() / "bench.json").string() +
                             " --profile " + (dir() / "profile.tsv").string());
  ASSERT_EQ(bench.exit_code, 0) << bench.output;
  // The operator profile of the 3 steps: the tokenizer's products among its rows.
  const std::string profile = read_file(dir() / "profile.tsv");
  EXPECT_EQ(profile.rfind("operator\tinput shapes\tcalls per step\t", 0), 0u) << profile.substr(0, 200);
  EXPECT_TRUE(profile.find("\naten::addmm\t") != std::string::npos ||
              profile.find("\naten::mm\t") != std::string::npos);
  std::ifstream bench_file(dir() / "bench.json");
  const nlohmann::json timed = nlohmann::json::parse(bench_file);
  EXPECT_EQ(timed["steps"], 2);
  EXPECT_GT(timed["seconds_per_step"].get<double>(), 0.0);
  EXPECT_NEAR(timed["frames_per_s"].get<double>() * timed["seconds_per_step"].get<double>(), 2 * 64, 1e-6)
      << "2 windows of 64 frames per step";
  EXPECT_GT(timed["peak_resident_mb"].get<double>(), 10.0);
  // The bound: the step's products (counted as tests/flop_counter_test.cpp checks) at the
  // measured throughput.
  EXPECT_GT(timed["gflop_per_step"].get<double>(), 0.0);
  EXPECT_NEAR(timed["compute_bound_s"].get<double>(),
              timed["gflop_per_step"].get<double>() / timed["matmul_gflops_per_s"].get<double>(), 1e-9);
  EXPECT_NEAR(timed["p50_over_bound"].get<double>(),
              timed["seconds_per_step_p50"].get<double>() / timed["compute_bound_s"].get<double>(), 1e-6);
  EXPECT_NE(test::run_cli("bench train --stage nothing").exit_code, 0);

  auto missing = test::run_cli("eval reconstruction --run-dir " + (dir() / "nothing").string() + " --set data.root=" + packed());
  EXPECT_EQ(missing.exit_code, 2);
  EXPECT_NE(missing.output.find("no tokenizer checkpoint"), std::string::npos) << missing.output;
}

TEST_F(PipelineSmoke, Transformers) {
  // The transformers on the trained tokenizer's tokens: validation at step 1 (untrained)
  // and at the end.
  for (const auto& [stage, metric, steps] : {std::tuple{"mask", "val_masked_accuracy", 200},
                                             std::tuple{"residual", "val_token_accuracy", 200},
                                             std::tuple{"length", "val_accuracy", 150}}) {
    const std::string s = std::string(" --set train.") + stage + ".";
    auto untrained_run = test::run_cli(std::string("train ") + stage + " " + stages() + s + "steps=1" + s + "validate_every=1");
    ASSERT_EQ(untrained_run.exit_code, 0) << untrained_run.output;
    auto trained_run = test::run_cli(std::string("train ") + stage + " --resume " + stages() + s + "steps=" +
                                     std::to_string(steps) + s + "validate_every=" + std::to_string(steps));
    ASSERT_EQ(trained_run.exit_code, 0) << trained_run.output;
    const auto val = read_lines(run() + "/" + stage + "/metrics.jsonl", "val");
    EXPECT_EQ(val.back()["step"], steps) << stage;
    const double before = val.front()[metric].get<double>(), after = val.back()[metric].get<double>();
    if (std::string(stage) == "length") {
      // 100 training clips say little about durations: the estimator fits them (train
      // loss falls) but over-fits the val split; best.pt keeps its lowest val loss.
      const auto train = read_lines(run() + "/length/metrics.jsonl", "train");
      EXPECT_LT(train.back()["cross_entropy"].get<double>(), 0.9 * train.front()["cross_entropy"].get<double>());
      continue;
    }
    const double loss_before = val.front()["val_loss"].get<double>(), loss_after = val.back()["val_loss"].get<double>();
    EXPECT_LT(loss_after, 0.95 * loss_before) << stage << ": val_loss " << loss_before << " -> " << loss_after;
    EXPECT_GT(after, 1.5 * before + 0.01) << stage << ": " << metric << " " << before << " -> " << after;
  }
  EXPECT_TRUE(std::filesystem::exists(run() + "/tokens/train.h5"));
  EXPECT_TRUE(std::filesystem::exists(run() + "/text/vocabulary.json"));
}

TEST_F(PipelineSmoke, Generate) {
  // Generation: a fixed length, then the length estimator's; same seed, same motion.
  auto fixed = test::run_cli(generate() + " --seconds 3 --out " + (dir() / "walk.npy").string());
  ASSERT_EQ(fixed.exit_code, 0) << fixed.output;
  const auto features = read_npy<float>((dir() / "walk.npy").string());
  const auto joints = read_npy<float>((dir() / "walk_joints.npy").string());
  EXPECT_EQ(features.shape, (std::vector<int64_t>{60, 263}));
  EXPECT_EQ(joints.shape, (std::vector<int64_t>{60, 22, 3}));
  for (float v : joints.data) ASSERT_TRUE(std::isfinite(v));
  auto again = test::run_cli(generate() + " --seconds 3 --out " + (dir() / "again.npy").string());
  ASSERT_EQ(again.exit_code, 0) << again.output;
  EXPECT_EQ(read_npy<float>((dir() / "again.npy").string()).data, features.data);
  auto estimated = test::run_cli(generate() + " --out " + (dir() / "estimated.npy").string());
  ASSERT_EQ(estimated.exit_code, 0) << estimated.output;
  EXPECT_GE(read_npy<float>((dir() / "estimated.npy").string()).shape[0], 8);

  for (const std::string& bad : {std::string("--text ' ' --seconds 3"), std::string("--text walk --seconds 100")}) {
    auto r = test::run_cli("generate " + stages() + " " + bad + " --out " + (dir() / "bad.npy").string());
    EXPECT_EQ(r.exit_code, 2) << r.output;
  }
}

TEST_F(PipelineSmoke, Evaluator) {
  // The evaluator, trained on the same data, then the text-to-motion protocol.
  auto evaluator_untrained = test::run_cli("train evaluator " + stages() + " --set train.evaluator.steps=1 --set train.evaluator.validate_every=1");
  ASSERT_EQ(evaluator_untrained.exit_code, 0) << evaluator_untrained.output;
  auto evaluator = test::run_cli("train evaluator --resume " + stages() +
                                 " --set train.evaluator.steps=200 --set train.evaluator.validate_every=200");
  ASSERT_EQ(evaluator.exit_code, 0) << evaluator.output;
  const auto evaluator_val = read_lines(run() + "/evaluator/metrics.jsonl", "val");
  EXPECT_GT(evaluator_val.back()["r_precision_top1"].get<double>(),
            evaluator_val.front()["r_precision_top1"].get<double>() + 0.1);
  // Its co-embeddings from the command line: texts as word/POS tokens, motions as raw
  // feature files; a motion embeds the same alone or beside others.
  {
    std::ofstream texts(dir() / "tokens.txt");
    texts << "a/DET person/NOUN walk/VERB forward/ADV\na/DET person/NOUN jump/VERB\n";
    std::ofstream one(dir() / "one.txt");
    one << (dir() / "walk.npy").string() << "\n";
    std::ofstream two(dir() / "two.txt");
    two << (dir() / "estimated.npy").string() << "\n" << (dir() / "walk.npy").string() << "\n";
  }
  const std::string embed = "evaluator embed --evaluator " + run() + "/evaluator --out ";
  auto text_embeddings = test::run_cli(embed + (dir() / "texts.npy").string() + " --texts " + (dir() / "tokens.txt").string());
  ASSERT_EQ(text_embeddings.exit_code, 0) << text_embeddings.output;
  EXPECT_EQ(read_npy<float>((dir() / "texts.npy").string()).shape, (std::vector<int64_t>{2, 128}));
  auto alone = test::run_cli(embed + (dir() / "one.npy").string() + " --motions " + (dir() / "one.txt").string());
  auto pair = test::run_cli(embed + (dir() / "two.npy").string() + " --motions " + (dir() / "two.txt").string());
  ASSERT_EQ(alone.exit_code, 0) << alone.output;
  ASSERT_EQ(pair.exit_code, 0) << pair.output;
  const auto one_row = read_npy<float>((dir() / "one.npy").string()), two_rows = read_npy<float>((dir() / "two.npy").string());
  ASSERT_EQ(two_rows.shape, (std::vector<int64_t>{2, 128}));
  for (size_t k = 0; k < 128; ++k) EXPECT_NEAR(two_rows.data[128 + k], one_row.data[k], 1e-5) << k;
  auto both = test::run_cli(embed + (dir() / "x.npy").string() + " --texts a --motions b");
  EXPECT_EQ(both.exit_code, 2) << both.output;

  // With an evaluator, the tokenizer round trip also gets its FID.
  auto reconstruction = test::run_cli("eval reconstruction --run-dir " + run() + " --set data.root=" + packed());
  ASSERT_EQ(reconstruction.exit_code, 0) << reconstruction.output;
  std::ifstream reconstruction_file(run() + "/eval/reconstruction.json");
  EXPECT_GE(nlohmann::json::parse(reconstruction_file)["fid"].get<double>(), 0.0);
}

TEST_F(PipelineSmoke, Protocols) {
  const std::string protocol = " --set eval.repeats=2 --set eval.batch_size=8 --set eval.diversity_pairs=8"
                               " --set eval.mm_samples=2 --set eval.mm_repeats=4 --set eval.mm_pairs=2";
  auto t2m = test::run_cli("eval t2m " + stages() + protocol);
  ASSERT_EQ(t2m.exit_code, 0) << t2m.output;
  std::ifstream t2m_file(run() + "/eval/t2m.json");
  const auto t2m_report = nlohmann::json::parse(t2m_file);
  EXPECT_EQ(t2m_report["repeats"], 2);
  for (const char* key : {"fid", "r_precision_top1", "r_precision_top2", "r_precision_top3", "mm_dist", "diversity",
                          "multimodality"})
    EXPECT_TRUE(std::isfinite(t2m_report["generated"][key]["mean"].get<double>())) << key;
  // Real motions against their own captions: far above the 1/8 of chance.
  EXPECT_GT(t2m_report["real"]["r_precision_top1"]["mean"].get<double>(), 0.3);
  EXPECT_GE(t2m_report["real"]["r_precision_top3"]["mean"].get<double>(),
            t2m_report["real"]["r_precision_top1"]["mean"].get<double>());
  EXPECT_TRUE(std::filesystem::exists(run() + "/eval/t2m.md"));
  // Composition, HumanML3D-style: compositions drawn from the clips and sub-clips (the
  // training split: the smoke set's test split is too small), written as a FlowMDM
  // evaluation file and evaluated from it.
  const std::string composition_options = " --split train --set eval.composition_repeats=1"
                                          " --set eval.transition_window=20 --set eval.composition_count=2"
                                          " --set eval.composition_segments=8 --set eval.reference_min_frames=40";
  const std::string compositions = (dir() / "compositions.json").string();
  auto drawn = test::run_cli("eval compositions " + stages() + composition_options + " --out " + compositions);
  ASSERT_EQ(drawn.exit_code, 0) << drawn.output;
  const auto file = read_json(compositions);
  ASSERT_EQ(file.size(), 2u);
  for (const auto& entry : file) {
    ASSERT_EQ(entry["text"].size(), 8u);
    ASSERT_EQ(entry["lengths"].size(), 8u);
    for (const auto& length : entry["lengths"]) EXPECT_TRUE(length >= 40 && length <= 199) << length;
  }
  for (const std::string data_kind : {"humanml3d", "babel"}) {
    const std::string source = data_kind == "babel" ? " --set eval.composition_data=babel"
                                                      " --set eval.reference_min_frames=30 --set eval.reference_max_frames=200"
                                                    : " --set eval.compositions=" + compositions;
    auto composition = test::run_cli("eval composition " + stages() + protocol + composition_options + source);
    ASSERT_EQ(composition.exit_code, 0) << data_kind << ": " << composition.output;
    const auto report = read_json(run() + "/eval/composition.json");
    EXPECT_EQ(report["samples"], 16) << data_kind;  // 2 compositions of 8 segments, none left out
    for (const char* key : {"subseq_fid", "subseq_r_precision_top1", "subseq_mm_dist", "trans_fid", "peak_jerk", "auj"})
      EXPECT_TRUE(std::isfinite(report["generated"][key]["mean"].get<double>())) << data_kind << " " << key;
    EXPECT_EQ(report["generated"]["windows_left_out"]["mean"].get<double>(), 0.0) << data_kind;
    EXPECT_GT(report["real"]["gt_mean_jerk"]["mean"].get<double>(), 0.0) << data_kind;
    // Real subsequences against their own captions: above the 1/8 of chance.
    EXPECT_GT(report["real"]["subseq_r_precision_top3"]["mean"].get<double>(), 0.375) << data_kind;
  }
}

TEST_F(PipelineSmoke, Stream) {
  // The run's text encoder from the command line (here the small one trained with the
  // mask stage): the same caption gives the same features, another caption others.
  {
    std::ofstream captions(dir() / "captions.txt");
    captions << "a person walks forward\na person jumps\na person walks forward\n";
  }
  auto encoded = test::run_cli("text encode " + stages() + " --file " + (dir() / "captions.txt").string() + " --out " +
                               (dir() / "text.npy").string() + " --tokens-out " + (dir() / "text_tokens.npy").string());
  ASSERT_EQ(encoded.exit_code, 0) << encoded.output;
  const auto pooled = read_npy<float>((dir() / "text.npy").string());
  ASSERT_EQ(pooled.shape, (std::vector<int64_t>{3, 128}));
  const auto states = read_npy<float>((dir() / "text_tokens.npy").string());
  ASSERT_EQ(states.shape.size(), 3u);
  EXPECT_EQ(states.shape[0], 3);
  EXPECT_EQ(states.shape[2], 128);
  const auto row_distance = [&](int a, int b) {
    double largest = 0;
    for (int k = 0; k < 128; ++k) largest = std::max<double>(largest, std::abs(pooled.data[a * 128 + k] - pooled.data[b * 128 + k]));
    return largest;
  };
  EXPECT_LT(row_distance(0, 2), 1e-5);  // the same caption, batch rows apart
  EXPECT_GT(row_distance(0, 1), 1e-2);

  // Streaming: three instructions -> one continuous motion and its exports.
  {
    std::ofstream prompts(dir() / "prompts.txt");
    prompts << "a person walks forward | 2\n# a comment\n\na person jumps | 1.6\nsomeone waves the right hand | 2\n";
  }
  auto streamed = test::run_cli("stream " + stages() + " --prompts " + (dir() / "prompts.txt").string() + " --out " +
                                (dir() / "stream").string());
  ASSERT_EQ(streamed.exit_code, 0) << streamed.output;
  const auto stream_joints = read_npy<float>((dir() / "stream/joints.npy").string());
  EXPECT_EQ(stream_joints.shape, (std::vector<int64_t>{40 + 32 + 40, 22, 3}));
  // Continuous root: no jump between consecutive frames, segment joins included.
  double largest_step = 0;
  for (int64_t t = 1; t < stream_joints.shape[0]; ++t)
    for (int k = 0; k < 3; ++k)
      largest_step = std::max<double>(largest_step, std::abs(stream_joints.data[t * 66 + k] - stream_joints.data[(t - 1) * 66 + k]));
  EXPECT_LT(largest_step, 0.3);
  std::ifstream timing_file(dir() / "stream/timing.json");
  const auto timing = nlohmann::json::parse(timing_file);
  ASSERT_EQ(timing.size(), 3u);
  EXPECT_EQ(timing[1]["text"], "a person jumps");
  EXPECT_LE(timing[1]["to_first_frame_s"].get<double>(), timing[1]["to_last_frame_s"].get<double>());
  EXPECT_TRUE(std::filesystem::exists(dir() / "stream/motion.bvh"));
  std::ifstream html(dir() / "stream/motion.html");
  const std::string page((std::istreambuf_iterator<char>(html)), std::istreambuf_iterator<char>());
  EXPECT_NE(page.find("someone waves the right hand"), std::string::npos);
  // The stream's viewer plays in a real browser (skipped only where none can be installed).
  if (test::browser_missing().empty()) {
    const auto report = test::check_page((dir() / "stream/motion.html").string(), {"--interval-ms", "400"});
    EXPECT_TRUE(report["console_errors"].empty() && report["page_errors"].empty()) << report;
    EXPECT_GT(report["drawn_fraction"].get<double>(), 0.02) << report;
    EXPECT_GT(report["changed_fraction"].get<double>(), 0.0) << report;
  }
  {
    std::ofstream bad(dir() / "bad_prompts.txt");
    bad << "walk | 2\njump | soon\n";
  }
  auto bad_stream = test::run_cli("stream " + stages() + " --prompts " + (dir() / "bad_prompts.txt").string() + " --out " +
                                  (dir() / "bad_stream").string());
  EXPECT_EQ(bad_stream.exit_code, 2) << bad_stream.output;
  EXPECT_NE(bad_stream.output.find("bad_prompts.txt:2"), std::string::npos) << bad_stream.output;
  auto html_out = test::run_cli(generate() + " --seconds 2 --out " + (dir() / "walk.html").string());
  EXPECT_EQ(html_out.exit_code, 0) << html_out.output;

  auto no_run = test::run_cli("generate --run-dir " + (dir() / "nothing").string() + " --text walk --out " +
                                 (dir() / "bad.npy").string());
  EXPECT_EQ(no_run.exit_code, 2) << no_run.output;
  EXPECT_NE(no_run.output.find("checkpoint"), std::string::npos) << no_run.output;

  // An instruction without a duration needs the length estimator: a run without one gets
  // the usual message and exit code from inside the streaming engine, not an abort.
  const std::filesystem::path no_length = dir() / "run_without_length";
  std::filesystem::copy(run(), no_length, std::filesystem::copy_options::recursive);
  std::filesystem::remove_all(no_length / "length");
  {
    std::ofstream prompts(dir() / "no_duration.txt");
    prompts << "a person walks forward | 1\na person jumps\n";
  }
  auto unsized = test::run_cli("stream --run-dir " + no_length.string() + " --set data.root=" + packed() +
                               " --prompts " + (dir() / "no_duration.txt").string() + " --out " +
                               (dir() / "unsized").string());
  EXPECT_EQ(unsized.exit_code, 2) << unsized.output;
  EXPECT_NE(unsized.output.find("motionstream train length"), std::string::npos) << unsized.output;
}

// 2 frames per token (tokenizer.down_t = 1) instead of the paper's 4: the tokenizer, the
// transformers, generate and stream all follow the tokenizer's own frames per token.
TEST_F(PipelineSmoke, Downsampling) {
  const std::string run2 = (dir() / "run_down1").string();
  const std::string options = "--run-dir " + run2 + " --set data.root=" + packed() + " --set tokenizer.down_t=1";
  auto tokenizer = test::run_cli("train tokenizer " + options +
                                 " --set train.tokenizer.steps=30 --set train.tokenizer.validate_every=30");
  ASSERT_EQ(tokenizer.exit_code, 0) << tokenizer.output;
  for (const std::string stage : {"mask", "residual"}) {
    auto r = test::run_cli("train " + stage + " " + options + " --set train." + stage + ".steps=20 --set train." + stage +
                           ".validate_every=20");
    ASSERT_EQ(r.exit_code, 0) << r.output;
  }
  auto generated = test::run_cli("generate " + options + " --text 'a person walks forward' --seconds 2 --out " +
                                 (dir() / "down1.npy").string());
  ASSERT_EQ(generated.exit_code, 0) << generated.output;
  EXPECT_EQ(read_npy<float>((dir() / "down1.npy").string()).shape, (std::vector<int64_t>{40, 263}));
  {
    std::ofstream prompts(dir() / "down1_prompts.txt");
    prompts << "a person walks forward | 1.5\na person jumps | 1\n";
  }
  auto streamed = test::run_cli("stream " + options + " --prompts " + (dir() / "down1_prompts.txt").string() +
                                " --out " + (dir() / "down1_stream").string());
  ASSERT_EQ(streamed.exit_code, 0) << streamed.output;
  EXPECT_EQ(read_npy<float>((dir() / "down1_stream/motion.npy").string()).shape, (std::vector<int64_t>{30 + 20, 263}));
  // A training window that is not a whole number of tokens is refused before any work.
  auto odd = test::run_cli("train tokenizer " + options + " --set tokenizer.down_t=3 --set train.tokenizer.window=60");
  EXPECT_EQ(odd.exit_code, 2) << odd.output;
  EXPECT_NE(odd.output.find("train.tokenizer.window"), std::string::npos) << odd.output;
}

}  // namespace
}  // namespace ms

// The studio's stage comes last, on its own: only a build with the studio has `serve` and
// links the HTTP client that drives it.
#ifdef MS_HAVE_STUDIO
#include <signal.h>

#include <thread>

// After Eigen: <resolv.h>, which httplib includes, defines a macro `_res` that Eigen's
// headers use as a parameter name.
#include <httplib.h>

namespace ms {
namespace {

// The studio on the trained run, as a person would start it: one instruction over HTTP,
// its frames in the state and the downloads, and SIGTERM stopping it with exit code 0.
TEST_F(PipelineSmoke, Serve) {
  const std::filesystem::path log = dir() / "serve.log";
  const pid_t server = test::start_cli("serve " + stages() + " --port 0 --lead 0", log);
  const std::string banner = "serving the studio at http://127.0.0.1:";
  int port = 0;
  for (int i = 0; i < 600 && port == 0; ++i) {
    std::this_thread::sleep_for(std::chrono::milliseconds(100));
    const std::string text = read_file(log);
    if (const size_t at = text.find(banner); at != std::string::npos) port = std::stoi(text.substr(at + banner.size()));
  }
  ASSERT_GT(port, 0) << read_file(log);
  httplib::Client client("127.0.0.1", port);
  const auto page = client.Get("/");
  ASSERT_TRUE(page);
  EXPECT_NE(page->body.find("SkeletonView"), std::string::npos);
  const auto sent = client.Post("/api/instructions", R"({"text": "a person walks forward", "seconds": 2})", "application/json");
  ASSERT_TRUE(sent);
  EXPECT_EQ(sent->status, 202) << sent->body;
  nlohmann::json state;
  for (int i = 0; i < 600; ++i) {
    state = nlohmann::json::parse(client.Get("/api/state")->body);
    if (state["finished"] == 1) break;
    std::this_thread::sleep_for(std::chrono::milliseconds(100));
  }
  EXPECT_EQ(state["finished"], 1) << state;
  EXPECT_EQ(state["frames"], 40);
  const auto joints = client.Get("/api/joints.npy");
  ASSERT_TRUE(joints);
  EXPECT_EQ(parse_npy<float>(joints->body, "joints.npy").shape, (std::vector<int64_t>{40, 22, 3}));
  ::kill(server, SIGTERM);
  int status = 0;
  ASSERT_EQ(::waitpid(server, &status, 0), server);
  EXPECT_TRUE(WIFEXITED(status) && WEXITSTATUS(status) == 0) << read_file(log);
  EXPECT_NE(read_file(log).find("stopped; the default session streamed 1 instructions, 40 frames"), std::string::npos)
      << read_file(log);
  // The default session's files, under their final names in the run's sessions folder.
  std::vector<std::filesystem::path> folders;
  for (const auto& entry : std::filesystem::directory_iterator(std::filesystem::path(run()) / "sessions"))
    if (entry.path().filename().string().rfind("default-", 0) == 0) folders.push_back(entry.path());
  ASSERT_EQ(folders.size(), 1u);
  EXPECT_EQ(read_npy<float>(folders[0] / "joints.npy").shape, (std::vector<int64_t>{40, 22, 3}));
}

// `bench serve --trained` on the trained run: two interrupts and two ordinary joins, each
// scored in its transition window as the composition protocol scores joins.
TEST_F(PipelineSmoke, ServeBenchScoresTheJoinsAtInterrupts) {
  const std::filesystem::path json = dir() / "bench_serve.json";
  auto bench = test::run_cli("bench serve --trained " + stages() +
                             " --sessions 1 --seconds 3 --motion-seconds 3 --interrupts 2 --json " + json.string());
  ASSERT_EQ(bench.exit_code, 0) << bench.output;
  const nlohmann::json result = read_json(json);
  EXPECT_EQ(result["weights"], "trained (" + run() + ")");
  const nlohmann::json& joins = result["interrupts"]["joins"];
  EXPECT_EQ(joins["window_frames"], 60);
  for (const char* kind : {"at_interrupts", "ordinary"}) {
    SCOPED_TRACE(kind);
    EXPECT_EQ(joins[kind]["transitions"], 2);
    EXPECT_GT(joins[kind]["peak_jerk"].get<double>(), 0.0);
    EXPECT_GT(joins[kind]["auj"].get<double>(), 0.0);
  }
  EXPECT_NE(joins["at_interrupts"]["peak_jerk"], joins["ordinary"]["peak_jerk"]);  // two motions, two scores
}

}  // namespace
}  // namespace ms
#else
namespace ms {
namespace {

TEST_F(PipelineSmoke, Serve) {
  GTEST_SKIP() << "this build has no studio (MS_STUDIO=OFF or cpp-httplib not found at configure time)";
}
TEST_F(PipelineSmoke, ServeBenchScoresTheJoinsAtInterrupts) {
  GTEST_SKIP() << "this build has no studio (MS_STUDIO=OFF or cpp-httplib not found at configure time)";
}

}  // namespace
}  // namespace ms
#endif
