// The experiment runner (src/experiment): sweep files, the job plan with its links and
// stamps, the local backend (on a stand-in binary that records its arguments), the
// SLURM scripts, and the report.
#include <fcntl.h>
#include <gtest/gtest.h>
#include <sys/file.h>
#include <unistd.h>

#include <chrono>
#include <cmath>
#include <fstream>
#include <map>
#include <nlohmann/json.hpp>
#include <regex>
#include <sstream>
#include <thread>

#include "src/experiment/plan.h"
#include "src/experiment/report.h"
#include "src/experiment/slurm.h"
#include "src/experiment/sweep.h"
#include "src/util/error.h"
#include "src/util/files.h"
#include "tests/browser_check.h"
#include "tests/expect_error.h"
#include "tests/humanml3d_fixture.h"
#include "tests/test_support.h"

namespace ms::experiment {
namespace {

namespace fs = std::filesystem;

const char* kSweep = R"(# two variants, two seeds
run_root: RUN_ROOT
seeds: [1, 2]
set: {eval.repeats: 2}
data: {clips: 40, sequences: 4}
protocols: [t2m, composition]
variants:
  - name: full
  - name: R1
    set: {mask.compression: 1}
    train: [mask]
  - name: nomem
    set: {generate.memory_tokens: 0}
    train: []
report:
  t2m: [fid, r_precision_top1]
paper:
  source: MotionStream paper
  t2m: {R1: {from: "Table 4, row Baseline", fid: 0.077}}
slurm: [--time=01:00:00]
)";

fs::path write_sweep(const test::ScratchDir& dir, const std::string& text = kSweep) {
  std::string content = std::regex_replace(text, std::regex("RUN_ROOT"), (dir / "runs").string());
  test::write_text(dir / "exp.yaml", content);
  return dir / "exp.yaml";
}

std::string error_of(const fs::path& file) {
  try {
    load_sweep(file);
  } catch (const UsageError& e) {
    return e.what();
  }
  return "";
}

const Job& job(const std::vector<Job>& jobs, const std::string& id) {
  for (const auto& j : jobs)
    if (j.id == id) return j;
  throw std::runtime_error("no job " + id);
}

bool waits_for(const std::vector<Job>& jobs, const std::string& id, const std::string& other) {
  for (size_t a : job(jobs, id).after)
    if (jobs[a].id == other) return true;
  return false;
}

TEST(SweepFile, ReadsVariantsSeedsAndPaperRows) {
  test::ScratchDir dir("sweep_file");
  const Sweep sweep = load_sweep(write_sweep(dir));
  EXPECT_EQ(sweep.name, "exp");
  EXPECT_EQ(sweep.seeds, (std::vector<int64_t>{1, 2}));
  ASSERT_EQ(sweep.variants.size(), 3u);
  EXPECT_EQ(sweep.variants[0].train, kModelStages);  // the first variant trains everything
  EXPECT_EQ(sweep.variants[1].train, (std::vector<std::string>{"mask"}));
  EXPECT_TRUE(sweep.variants[2].train.empty());
  EXPECT_EQ(sweep.variants[1].overrides, (std::vector<std::string>{"mask.compression=1"}));
  EXPECT_DOUBLE_EQ(sweep.paper_rows.at("t2m").at("R1").metrics.at("fid"), 0.077);
  EXPECT_EQ(sweep.paper_rows.at("t2m").at("R1").from, "Table 4, row Baseline");
  EXPECT_EQ(sweep.paper_rows.at("t2m").at("R1").metrics.count("from"), 0u);
  EXPECT_EQ(sweep.slurm_options, (std::vector<std::string>{"--time=01:00:00"}));
  const auto overrides = variant_overrides(sweep, sweep.variants[1], 2);
  EXPECT_NE(std::find(overrides.begin(), overrides.end(), "seed=2"), overrides.end());
  EXPECT_NE(std::find(overrides.begin(), overrides.end(), "run_dir=" + (dir / "runs" / "R1" / "seed2").string()),
            overrides.end());
}

TEST(SweepFile, ErrorsNameTheFileLineAndKey) {
  test::ScratchDir dir("sweep_errors");
  const auto with = [&](const std::string& from, const std::string& to) {
    return error_of(write_sweep(dir, std::regex_replace(kSweep, std::regex(from), to)));
  };
  EXPECT_NE(with("protocols:", "protocol:").find("exp.yaml:6: protocol: unknown key"), std::string::npos);
  EXPECT_NE(with("train: \\[mask\\]", "train: [mask, decoder]").find("'decoder' is not one of tokenizer"),
            std::string::npos);
  EXPECT_NE(with("mask.compression: 1", "mask.compresion: 1").find("variant R1"), std::string::npos);
  EXPECT_NE(with("name: nomem", "name: R1").find("'R1' appears twice"), std::string::npos);
  EXPECT_NE(with("seeds: \\[1, 2\\]", "seeds: []").find("seeds"), std::string::npos);
  EXPECT_NE(with("t2m: \\{R1:", "t2m: {R9:").find("'R9' is not a variant"), std::string::npos);
  EXPECT_NE(with("t2m: \\{R1:", "speed: {R1:").find("paper.speed: unknown key"), std::string::npos);
  // A paper row names where it is read: without `from` the file is refused.
  EXPECT_NE(with("from: \"Table 4, row Baseline\", ", "").find("paper.t2m.R1.from: name the table and row"),
            std::string::npos);
  EXPECT_NE(with("protocols: \\[t2m, composition\\]", "protocols: [t2m, speed]").find("'speed'"), std::string::npos);
  EXPECT_NE(error_of(dir / "missing.yaml").find("not found"), std::string::npos);
}

TEST(SweepPlan, StagesInDependencyOrderSharedStagesLinked) {
  test::ScratchDir dir("sweep_plan");
  const Sweep sweep = load_sweep(write_sweep(dir));
  const std::vector<Job> jobs = plan_sweep(sweep, {});
  // data, evaluator, compositions; full: 4 stages + 2 protocols per seed; R1: mask + 2;
  // nomem: 2 protocols.
  EXPECT_EQ(jobs.size(), 3u + 2 * 6 + 2 * 3 + 2 * 2);
  EXPECT_TRUE(waits_for(jobs, "full/seed1/mask", "full/seed1/tokenizer"));
  EXPECT_TRUE(waits_for(jobs, "R1/seed2/mask", "full/seed2/tokenizer"));      // the shared tokenizer
  EXPECT_TRUE(waits_for(jobs, "R1/seed2/eval-t2m", "R1/seed2/mask"));         // its own mask
  EXPECT_TRUE(waits_for(jobs, "R1/seed2/eval-t2m", "full/seed2/residual"));   // the base's residual
  EXPECT_TRUE(waits_for(jobs, "nomem/seed1/eval-composition", "compositions"));
  EXPECT_TRUE(waits_for(jobs, "full/seed1/eval-t2m", "evaluator"));
  for (size_t i = 0; i < jobs.size(); ++i)
    for (size_t a : jobs[i].after) EXPECT_LT(a, i) << jobs[i].id << " runs before what it waits for";
  const Job& r1 = job(jobs, "R1/seed1/mask");
  EXPECT_EQ(r1.links.size(), 3u);  // tokenizer, residual, length
  EXPECT_EQ(r1.links[0].first, dir / "runs" / "R1" / "seed1" / "tokenizer");
  EXPECT_EQ(r1.links[0].second, fs::absolute(dir / "runs" / "full" / "seed1" / "tokenizer"));
  EXPECT_EQ(job(jobs, "nomem/seed1/eval-t2m").links.size(), 6u);  // every stage, the tokens and the text
  const std::string t2m = stamp_text(job(jobs, "R1/seed1/eval-t2m"));
  EXPECT_NE(t2m.find("eval t2m --set eval.repeats=2 --set mask.compression=1"), std::string::npos) << t2m;
  EXPECT_NE(t2m.find("--split test"), std::string::npos) << t2m;
  EXPECT_NE(t2m.find("eval.evaluator=" + (dir / "runs" / "evaluator" / "evaluator").string()), std::string::npos);
  EXPECT_NE(stamp_text(job(jobs, "R1/seed1/eval-composition")).find("eval.compositions="), std::string::npos);

  const std::vector<Job> only = plan_sweep(sweep, {"R1", 1});
  for (const auto& j : only) EXPECT_TRUE(j.id.find("seed2") == std::string::npos && j.id.rfind("nomem", 0) != 0) << j.id;
  EXPECT_TRUE(waits_for(only, "R1/seed1/eval-t2m", "full/seed1/length"));
  EXPECT_EQ(plan_seeds(sweep, {"", 4}), (std::vector<int64_t>{1, 2, 3, 4}));
  EXPECT_THROW(plan_sweep(sweep, {"R7", 0}), UsageError);
}

// A stand-in for the motionstream binary: appends its arguments to a log, fails on
// `eval t2m` when $FAIL_EVAL is set, and with $SLEEP takes that long, logging its begin
// and end to overlap.log.
std::string read_file_or_empty(const fs::path& path) { return fs::exists(path) ? read_file(path) : ""; }

fs::path fake_binary(const test::ScratchDir& dir) {
  const fs::path script = dir / "fake_motionstream";
  test::write_text(script, "#!/bin/sh\necho \"$*\" >> " + (dir / "calls.log").string() +
                               "\ncase \"$*\" in \"eval t2m\"*) [ -n \"$FAIL_EVAL\" ] && exit 3;; esac\n"
                               "if [ -n \"$SLEEP\" ]; then echo begin >> " + (dir / "overlap.log").string() +
                               "; sleep \"$SLEEP\"; echo end >> " + (dir / "overlap.log").string() + "; fi\nexit 0\n");
  fs::permissions(script, fs::perms::owner_all);
  return script;
}

TEST(SweepLocal, RunsWhatIsNotDoneLinksSharedStagesAndContinuesAfterAFailure) {
  test::ScratchDir dir("sweep_local");
  const Sweep sweep = load_sweep(write_sweep(dir));
  const fs::path binary = fake_binary(dir);
  setenv("FAIL_EVAL", "1", 1);
  std::vector<Job> jobs = plan_sweep(sweep, {"R1", 1});
  try {
    run_local(jobs, binary);
    ADD_FAILURE() << "the failing eval should stop the sweep";
  } catch (const DataError& e) {
    EXPECT_NE(std::string(e.what()).find("job R1/seed1/eval-t2m failed (exit code 3)"), std::string::npos) << e.what();
  }
  unsetenv("FAIL_EVAL");
  EXPECT_TRUE(fs::exists(dir / "runs" / "full" / "seed1" / "residual" / "sweep_stamp.txt"));
  EXPECT_FALSE(fs::exists(dir / "runs" / "full" / "seed1" / "mask"));  // R1 trains its own: the base's is not needed
  EXPECT_TRUE(fs::exists(dir / "runs" / "R1" / "seed1" / "mask" / "sweep_stamp.txt"));
  EXPECT_FALSE(fs::exists(dir / "runs" / "R1" / "seed1" / "eval" / "t2m_stamp.txt"));
  const std::string first_calls = read_file(dir / "calls.log");
  EXPECT_EQ(first_calls.find("synth --out"), 0u);

  // Started again: only what is not done runs.
  fs::remove(dir / "calls.log");
  jobs = plan_sweep(sweep, {"R1", 1});
  EXPECT_EQ(job(jobs, "full/seed1/tokenizer").state, Job::State::kDone);
  run_local(jobs, binary);
  const std::string second_calls = read_file(dir / "calls.log");
  EXPECT_EQ(second_calls.find("train tokenizer"), std::string::npos);
  EXPECT_EQ(second_calls.find("eval t2m"), 0u);
  EXPECT_TRUE(fs::is_symlink(dir / "runs" / "R1" / "seed1" / "tokenizer"));
  EXPECT_FALSE(fs::is_symlink(dir / "runs" / "R1" / "seed1" / "mask"));
  for (const auto& j : plan_sweep(sweep, {"R1", 1})) EXPECT_EQ(j.state, Job::State::kDone) << j.id;

  // A changed variant: its finished jobs belong to another config and are not reused.
  const std::string changed = std::regex_replace(kSweep, std::regex("mask.compression: 1"), "mask.compression: 4");
  const Sweep edited = load_sweep(write_sweep(dir, changed));
  try {
    plan_sweep(edited, {"R1", 1});
    ADD_FAILURE() << "a changed config must not reuse the old outputs";
  } catch (const UsageError& e) {
    EXPECT_NE(std::string(e.what()).find("job R1/seed1/mask"), std::string::npos) << e.what();
  }
}

TEST(SweepLocal, RunsMadeUnderAnotherConfigFileOrDefaultAreNotTakenForThisOne) {
  test::ScratchDir dir("sweep_config_changed");
  test::write_text(dir / "base.yaml", "generate: {memory_tokens: 4}\n");
  const Sweep sweep =
      load_sweep(write_sweep(dir, std::regex_replace(kSweep, std::regex("seeds:"), "config: base.yaml\nseeds:")));
  std::vector<Job> jobs = plan_sweep(sweep, {"R1", 1});
  // The stamp records the values the commands resolve to, defaults included.
  const std::string stamp = stamp_text(job(jobs, "R1/seed1/mask"));
  EXPECT_NE(stamp.find("\ngenerate.memory_tokens=4\n"), std::string::npos) << stamp;
  EXPECT_NE(stamp.find("\ntokenizer.code_mask_fraction="), std::string::npos) << stamp;
  EXPECT_NE(stamp.find("\nmask.compression=1\n"), std::string::npos) << stamp;
  run_local(jobs, fake_binary(dir));
  for (const auto& j : plan_sweep(sweep, {"R1", 1})) EXPECT_EQ(j.state, Job::State::kDone) << j.id;

  // The config file changes, the sweep file and its command lines do not.
  test::write_text(dir / "base.yaml", "generate: {memory_tokens: 6}\n");
  const std::string changed = test::error_of<UsageError>([&] { plan_sweep(sweep, {"R1", 1}); });
  EXPECT_NE(changed.find("(it has `generate.memory_tokens=4`, this sweep now gives `generate.memory_tokens=6`)"),
            std::string::npos)
      << changed;
  // A stamp of an older motionstream (its commands alone) is not taken for this config either.
  test::write_text(dir / "base.yaml", "generate: {memory_tokens: 4}\n");
  const std::vector<Job> again = plan_sweep(sweep, {"R1", 1});
  const Job& mask = job(again, "R1/seed1/mask");
  std::string commands_only = stamp_text(mask);
  commands_only.resize(commands_only.size() - mask.config.size());
  test::write_text(mask.stamp, commands_only);
  const std::string older = test::error_of<UsageError>([&] { plan_sweep(sweep, {"R1", 1}); });
  EXPECT_NE(older.find("job R1/seed1/mask"), std::string::npos) << older;
  EXPECT_NE(older.find("(it ends where this sweep now gives `"), std::string::npos) << older;
}

TEST(SweepSlurm, OneArrayPerKindOfJobWithDependenciesAndRequeue) {
  test::ScratchDir dir("sweep_slurm");
  const Sweep sweep = load_sweep(write_sweep(dir));
  const std::vector<Job> jobs = plan_sweep(sweep, {"R1", 1});
  const fs::path submit = write_slurm(sweep, jobs, "/opt/ms/motionstream", dir / "slurm");
  const std::string text = read_file(submit);
  size_t scripts = 0;
  for (const auto& entry : fs::directory_iterator(dir / "slurm")) scripts += entry.path().extension() == ".sbatch";
  EXPECT_EQ(scripts, jobs.size());
  EXPECT_NE(text.find("job0=$(sbatch --parsable '"), std::string::npos) << text;
  EXPECT_NE(text.find("--dependency=afterok:$job0"), std::string::npos) << text;
  std::string mask_script;
  for (const auto& entry : fs::directory_iterator(dir / "slurm"))
    if (entry.path().filename().string().find("_mask.sbatch") != std::string::npos) mask_script = read_file(entry.path());
  EXPECT_NE(mask_script.find("#SBATCH --requeue"), std::string::npos);
  EXPECT_NE(mask_script.find("#SBATCH --time=01:00:00"), std::string::npos);
  EXPECT_NE(mask_script.find("\nsrun --kill-on-bad-exit=1 '/opt/ms/motionstream' 'train' 'mask' '--resume'"),
            std::string::npos) << mask_script;
  EXPECT_NE(mask_script.find("export MASTER_PORT=$((20000 + ${SLURM_JOB_ID:-0} % 20000))"), std::string::npos);
  EXPECT_NE(mask_script.find("ln -s"), std::string::npos);
  EXPECT_EQ(shell_quote("it's"), "'it'\\''s'");

  // The whole sweep with 2 seeds: one array per kind of job, over its variants and seeds.
  const std::vector<Job> all = plan_sweep(sweep, {"", 2});
  const std::string all_text = read_file(write_slurm(sweep, all, "/opt/ms/motionstream", dir / "slurm_all"));
  std::map<std::string, std::string> by_kind;  // kind -> script text
  for (const auto& entry : fs::directory_iterator(dir / "slurm_all"))
    if (entry.path().extension() == ".sbatch")
      by_kind[entry.path().stem().string().substr(3)] = read_file(entry.path());
  EXPECT_EQ(by_kind.size(), 9u);  // data, evaluator, compositions, 4 stages, 2 protocols
  const std::string& mask = by_kind["mask"];
  EXPECT_NE(mask.find("#SBATCH --array=0-3\n"), std::string::npos) << mask;  // full and R1, 2 seeds each
  EXPECT_NE(mask.find("3)  # R1/seed2/mask\n"), std::string::npos) << mask;
  EXPECT_NE(mask.find("'train' 'mask' '--resume'"), std::string::npos);
  EXPECT_NE(by_kind["eval-t2m"].find("#SBATCH --array=0-5\n"), std::string::npos);  // 3 variants x 2 seeds
  EXPECT_EQ(by_kind["data"].find("--array"), std::string::npos);                    // one job: no array
  // The mask array waits for the data and the whole tokenizer array, submitted before it.
  std::smatch tokenizer, mask_line;
  ASSERT_TRUE(std::regex_search(all_text, tokenizer, std::regex("job([0-9]+)=[^\n]*_tokenizer\\.sbatch")));
  ASSERT_TRUE(std::regex_search(all_text, mask_line, std::regex("job([0-9]+)=[^\n]*--dependency=afterok([^ ]*) [^\n]*_mask\\.sbatch")));
  EXPECT_LT(std::stoi(tokenizer[1]), std::stoi(mask_line[1]));
  EXPECT_EQ(mask_line[2].str(), ":$job0:$job" + tokenizer[1].str());
}

// Holds `job`'s lock as another sweep would, until destroyed or let go.
class OtherSweepsLock {
 public:
  explicit OtherSweepsLock(const Job& job) {
    fs::create_directories(job.stamp.parent_path());
    fd_ = ::open((job.stamp.string() + ".lock").c_str(), O_RDWR | O_CREAT, 0644);
    EXPECT_GE(fd_, 0);
    EXPECT_EQ(::flock(fd_, LOCK_EX), 0);
  }
  ~OtherSweepsLock() { let_go(); }
  void let_go() {
    if (fd_ >= 0) ::close(fd_);
    fd_ = -1;
  }

 private:
  int fd_ = -1;
};

TEST(SweepLocal, ASweepSharingTheRunRootWaitsForTheJobAnotherRunsThenSkipsIt) {
  test::ScratchDir dir("sweep_lock");
  const Sweep sweep = load_sweep(write_sweep(dir));
  const fs::path binary = fake_binary(dir);
  std::vector<Job> jobs = plan_sweep(sweep, {"full", 1});
  const Job& data = job(jobs, "data");
  OtherSweepsLock other(data);
  std::thread second([&] { run_local(jobs, binary); });
  std::this_thread::sleep_for(std::chrono::milliseconds(300));
  EXPECT_FALSE(fs::exists(dir / "calls.log"));  // waiting, not running the data job beside the other sweep
  // The other sweep finishes the job and lets go.
  test::write_text(data.stamp, stamp_text(data));
  other.let_go();
  second.join();
  const std::string calls = read_file(dir / "calls.log");
  EXPECT_EQ(calls.find("synth --out"), std::string::npos) << calls;  // done by the other: skipped
  EXPECT_EQ(calls.find("train evaluator"), 0u) << calls;
  for (const auto& j : jobs) EXPECT_EQ(j.state, Job::State::kDone) << j.id;
}

void write_eval(const fs::path& run_dir, double fid, double top1, const std::string& commit = "") {
  nlohmann::json j = {{"repeats", 2},
                            {"samples", 32},
                            {"generated", {{"fid", {{"mean", fid}, {"ci95", 0.5}}}, {"r_precision_top1", {{"mean", top1}, {"ci95", 0.01}}}}},
                            {"real", {{"r_precision_top1", {{"mean", 0.6}, {"ci95", 0.0}}}}}};
  if (!commit.empty()) j["commit"] = commit;
  fs::create_directories(run_dir / "eval");
  std::ofstream(run_dir / "eval" / "t2m.json") << j.dump();
}

TEST(SweepLocal, AJobAnotherSweepRunsIsPassedOverForOtherReadyWork) {
  test::ScratchDir dir("sweep_pass_over");
  const Sweep sweep = load_sweep(write_sweep(dir));
  const fs::path binary = fake_binary(dir);
  std::vector<Job> jobs = plan_sweep(sweep, {"full", 1});
  const Job& evaluator = job(jobs, "evaluator");
  OtherSweepsLock other(evaluator);  // another sweep trains the evaluator
  std::thread second([&] { run_local(jobs, binary); });
  // The stages need no evaluator: they run meanwhile; the evaluations wait for it.
  for (int i = 0; i < 100 && read_file_or_empty(dir / "calls.log").find("train length") == std::string::npos; ++i)
    std::this_thread::sleep_for(std::chrono::milliseconds(50));
  std::this_thread::sleep_for(std::chrono::milliseconds(200));
  const std::string meanwhile = read_file_or_empty(dir / "calls.log");
  EXPECT_NE(meanwhile.find("train tokenizer"), std::string::npos) << meanwhile;
  EXPECT_NE(meanwhile.find("train length"), std::string::npos) << meanwhile;
  EXPECT_EQ(meanwhile.find("eval t2m"), std::string::npos) << meanwhile;
  test::write_text(evaluator.stamp, stamp_text(evaluator));
  other.let_go();
  second.join();
  const std::string calls = read_file(dir / "calls.log");
  EXPECT_EQ(calls.find("train evaluator"), std::string::npos) << calls;  // the other sweep's
  EXPECT_NE(calls.find("eval t2m"), std::string::npos);
  for (const auto& j : jobs) EXPECT_EQ(j.state, Job::State::kDone) << j.id;
}

// The most commands overlap.log shows running at once.
int most_at_once(const fs::path& log) {
  int now = 0, most = 0;
  std::istringstream lines(read_file(log));
  for (std::string line; std::getline(lines, line);) most = std::max(most, now += line == "begin" ? 1 : -1);
  return most;
}

TEST(SweepLocal, JobsRunInParallelUpToTheLimitInDependencyOrder) {
  for (const int parallel : {1, 3}) {
    test::ScratchDir dir("sweep_parallel");
    const Sweep sweep = load_sweep(write_sweep(dir));
    const fs::path binary = fake_binary(dir);
    std::vector<Job> jobs = plan_sweep(sweep, {"", 2});
    setenv("SLEEP", "0.1", 1);
    run_local(jobs, binary, parallel);
    unsetenv("SLEEP");
    for (const auto& j : jobs) EXPECT_EQ(j.state, Job::State::kDone) << j.id;
    EXPECT_EQ(most_at_once(dir / "overlap.log"), parallel);  // 2 seeds x 3 variants give enough independent jobs
    // Dependency order held: every job's stamp is newer than those of the jobs it waits for.
    for (const auto& j : jobs)
      for (size_t a : j.after)
        EXPECT_GE(fs::last_write_time(j.stamp), fs::last_write_time(jobs[a].stamp)) << j.id << " after " << jobs[a].id;
  }
  test::ScratchDir dir("sweep_parallel_failure");
  const Sweep sweep = load_sweep(write_sweep(dir));
  std::vector<Job> jobs = plan_sweep(sweep, {"", 2});
  setenv("FAIL_EVAL", "1", 1);
  try {
    run_local(jobs, fake_binary(dir), 3);
    ADD_FAILURE() << "the failing eval should stop the sweep";
  } catch (const DataError& e) {
    EXPECT_NE(std::string(e.what()).find("/eval-t2m failed (exit code 3)"), std::string::npos) << e.what();
  }
  unsetenv("FAIL_EVAL");
}

TEST(SweepReport, MeanAndIntervalAcrossSeedsBesideThePaper) {
  test::ScratchDir dir("sweep_report");
  const Sweep sweep = load_sweep(write_sweep(dir));
  write_eval(dir / "runs" / "full" / "seed1", 1.0, 0.40);
  write_eval(dir / "runs" / "full" / "seed2", 3.0, 0.50);
  write_eval(dir / "runs" / "R1" / "seed1", 2.0, 0.45);  // one seed of two
  fs::create_directories(dir / "runs" / "R1" / "seed1" / "mask");
  std::ofstream(dir / "runs" / "R1" / "seed1" / "mask" / "metrics.jsonl")
      << "{\"split\":\"train\",\"step\":25,\"loss\":4.0}\n"
         "{\"split\":\"val\",\"step\":25,\"val_loss\":3.0,\"selected_by\":\"val_loss\"}\n"
         "{\"split\":\"train\",\"step\":50,\"loss\":3.5}\n"
         "{\"split\":\"val\",\"step\":50,\"val_loss\":2.5,\"selected_by\":\"val_loss\"}\n";
  const Report report = sweep_report(sweep, sweep.seeds);
  // The evaluations here recorded no commit (as those before commits were recorded).
  EXPECT_NE(report.markdown.find("The evaluations do not record the commit of their binary."), std::string::npos);
  // full: mean 2.0, population σ 1.0, 1.96·1/√2 = 1.386.
  EXPECT_NE(report.markdown.find("| ours: full | 2.000 ± 1.386 | 0.450 ± 0.069 |"), std::string::npos)
      << report.markdown;
  EXPECT_NE(report.markdown.find("| ours: R1 (1 of 2 seeds run) | 2.000 ± 0.500 | 0.450 ± 0.010 |"), std::string::npos);
  EXPECT_NE(report.markdown.find("| paper: R1 | 0.077 | – |"), std::string::npos);
  EXPECT_EQ(report.markdown.find("paper: R1", report.markdown.find("## composition")), std::string::npos)
      << "the paper's t2m row stays in the t2m table";
  EXPECT_NE(report.markdown.find("| ours: nomem (0 of 2 seeds run) | – | – |"), std::string::npos);
  // R1 ran one seed of two: no paired difference; nomem none.
  EXPECT_NE(report.markdown.find("| R1 − full | – | – |"), std::string::npos) << report.markdown;
  EXPECT_NE(report.markdown.find("| real motion | – | 0.600 |"), std::string::npos);
  // Under the table: where each paper row is read.
  EXPECT_NE(report.markdown.find("| real motion | – | 0.600 |\n\nPaper rows, MotionStream paper: R1 — Table 4, row Baseline.\n"),
            std::string::npos) << report.markdown;
  EXPECT_NE(report.csv.find("t2m,ours,full,fid,2,1.38593,2\n"), std::string::npos) << report.csv;
  EXPECT_NE(report.csv.find("t2m,paper,R1,fid,0.077,0,1\n"), std::string::npos);
  ASSERT_EQ(report.figures.size(), 2u);  // only R1's mask has a log: its loss and validation curves
  EXPECT_EQ(report.figures[0].first, "exp_mask_loss.svg");
  EXPECT_EQ(report.figures[1].first, "exp_mask_val.svg");
  const std::regex polyline("<polyline [^>]*points=\"([0-9.]+,[0-9.]+ ){2}\"/>");
  EXPECT_TRUE(std::regex_search(report.figures[0].second, polyline)) << report.figures[0].second;  // two train points
  EXPECT_TRUE(std::regex_search(report.figures[1].second, polyline));                              // two val points
  EXPECT_NE(report.figures[1].second.find("mask validation val_loss"), std::string::npos);
  write_report(report, sweep, dir / "out");
  EXPECT_TRUE(fs::exists(dir / "out" / "exp.md"));
  EXPECT_TRUE(fs::exists(dir / "out" / "exp_mask_loss.svg"));
}

TEST(SweepReport, PairedDifferencesUseStudentT) {
  // Differences 1, 2, 3: mean 2, s = 1, t(0.975, 2) = 4.303: 4.303 / √3 = 2.484.
  const PairedDifference d = paired_difference({1.0, 2.0, 3.0});
  EXPECT_DOUBLE_EQ(d.mean, 2.0);
  EXPECT_NEAR(d.half_width, 2.4843, 1e-4);
  // Two seeds, 0.5 and 0.7: mean 0.6, s = 0.1414, t(0.975, 1) = 12.706: 1.2706.
  EXPECT_NEAR(paired_difference({0.5, 0.7}).half_width, 1.2706, 1e-4);

  test::ScratchDir dir("sweep_paired");
  const Sweep sweep = load_sweep(write_sweep(dir));
  write_eval(dir / "runs" / "full" / "seed1", 10.0, 0.40);
  write_eval(dir / "runs" / "full" / "seed2", 20.0, 0.50);
  write_eval(dir / "runs" / "R1" / "seed1", 11.0, 0.30, "fedcba987654");  // worse by 1 and 2 in the two seeds
  write_eval(dir / "runs" / "R1" / "seed2", 22.0, 0.40, "fedcba987654");  // top-1 lower by 0.1 in both
  const Report report = sweep_report(sweep, sweep.seeds);
  EXPECT_NE(report.markdown.find("Evaluations made by the binaries of several commits: fedcba987654 (2 evaluations); "
                                 "not recorded (2 evaluations)."),
            std::string::npos) << report.markdown;
  // FID: mean 1.5, s = 0.707, 12.706 · 0.707 / √2 = 6.353: the interval holds 0. Top-1:
  // both -0.1, s = 0: the interval excludes 0.
  EXPECT_NE(report.markdown.find("| R1 − full | +1.500 ± 6.353 | -0.100 ± 0.000 * |"), std::string::npos)
      << report.markdown;
  EXPECT_NE(report.csv.find("t2m,paired_difference,R1,fid,1.5,6.35"), std::string::npos) << report.csv;
}

// A sweep asking for a trade-off figure: top-1 against FID, a point per variant with runs.
std::string with_tradeoff(const std::string& figure) {
  return std::regex_replace(kSweep, std::regex("slurm:"), "tradeoffs:\n  - " + figure + "\nslurm:");
}

TEST(SweepReport, TradeOffsPlotEachVariantsMeanAndIntervalOfOneMetricAgainstAnother) {
  test::ScratchDir dir("sweep_tradeoff");
  const Sweep sweep = load_sweep(write_sweep(dir, with_tradeoff("{x: t2m.fid, y: t2m.r_precision_top1}")));
  ASSERT_EQ(sweep.tradeoffs.size(), 1u);
  EXPECT_EQ(sweep.tradeoffs[0].x_protocol + " " + sweep.tradeoffs[0].x_metric, "t2m fid");
  EXPECT_EQ(sweep.tradeoffs[0].y_metric, "r_precision_top1");
  write_eval(dir / "runs" / "full" / "seed1", 1.0, 0.40, "0123456789ab");
  write_eval(dir / "runs" / "full" / "seed2", 3.0, 0.50, "0123456789ab");
  write_eval(dir / "runs" / "R1" / "seed1", 2.0, 0.45, "0123456789ab");  // nomem has no run: no point
  const Report report = sweep_report(sweep, sweep.seeds);
  // The report names the binary its evaluations came from.
  EXPECT_NE(report.markdown.find("\nEvaluations made by the binary of commit 0123456789ab.\n"), std::string::npos);
  const std::string name = "exp_t2m_r_precision_top1_vs_t2m_fid.svg";
  const auto figure = std::find_if(report.figures.begin(), report.figures.end(), [&](const auto& f) { return f.first == name; });
  ASSERT_NE(figure, report.figures.end());
  EXPECT_NE(report.markdown.find("## Trade-offs\n\n![t2m r_precision_top1 against t2m fid](" + name + ")"),
            std::string::npos) << report.markdown;
  const std::string& svg = figure->second;
  const std::regex point("<g class=\"point\">");
  EXPECT_EQ(std::distance(std::sregex_iterator(svg.begin(), svg.end(), point), std::sregex_iterator()), 2);
  EXPECT_NE(svg.find(">full</text>"), std::string::npos);
  EXPECT_NE(svg.find(">R1</text>"), std::string::npos);
  EXPECT_EQ(svg.find(">nomem</text>"), std::string::npos);
  // full's x: mean 2 ± 1.386 over its seeds; R1's one run: 2 ± its own 0.5. The axis spans
  // full's bars, 0.614..3.386, and a tenth of that on each side.
  EXPECT_NE(svg.find(">0.3369</text>"), std::string::npos) << svg;
  EXPECT_NE(svg.find(">3.663</text>"), std::string::npos) << svg;
  // Only protocol.metric of the sweep's protocols.
  EXPECT_NE(error_of(write_sweep(dir, with_tradeoff("{x: speed.fid, y: t2m.fid}"))).find("tradeoffs[0].x: 'speed.fid' is not"),
            std::string::npos);
  EXPECT_NE(error_of(write_sweep(dir, with_tradeoff("{x: t2m.fid}"))).find("tradeoffs[0].y: expected protocol.metric"),
            std::string::npos);
}

TEST(SweepReport, FiguresDrawInABrowserWithoutErrors) {
  // Skipped, naming what is absent, only where no browser could be installed:
  // scripts/setup.sh installs chromium and playwright-core, so CI always runs it.
  if (const std::string why = test::browser_missing(); !why.empty()) GTEST_SKIP() << why;
  test::ScratchDir dir("sweep_figures");
  const Sweep sweep = load_sweep(write_sweep(dir));
  for (const char* variant : {"full", "R1"}) {
    fs::create_directories(dir / "runs" / variant / "seed1" / "mask");
    std::ofstream log(dir / "runs" / variant / "seed1" / "mask" / "metrics.jsonl");
    for (int step = 25; step <= 500; step += 25)
      log << nlohmann::json{{"split", "train"}, {"step", step}, {"loss", 5.0 / std::sqrt(step)}}.dump() << "\n"
          << nlohmann::json{{"split", "val"}, {"step", step}, {"val_loss", 6.0 / std::sqrt(step)}, {"selected_by", "val_loss"}}.dump()
          << "\n";
  }
  const Report report = sweep_report(sweep, sweep.seeds);
  write_report(report, sweep, dir / "out");
  ASSERT_EQ(report.figures.size(), 2u);  // the mask's loss and validation curves
  for (const auto& figure : report.figures) {
    const std::string name = figure.first;
    const nlohmann::json seen = test::check_page((dir / "out" / name).string(),
                                                 {"--count", "polyline", "--count", "text", "--screenshot",
                                                  (dir / (name + ".png")).string()});
    ASSERT_FALSE(seen.is_null());
    EXPECT_TRUE(seen["console_errors"].empty() && seen["page_errors"].empty()) << seen.dump();
    EXPECT_EQ(seen["counts"]["polyline"], 2) << name;  // one line per variant: the SVG parsed and laid out
    EXPECT_EQ(seen["counts"]["text"], 9) << name;      // title, 4 axis ends, 2 axis labels, 2 legend entries
    EXPECT_GT(seen["drawn_fraction"].get<double>(), 0.005) << name << ": the screenshot is blank";
    EXPECT_TRUE(fs::exists(dir / (name + ".png")));
  }
}

TEST(SweepFile, EveryShippedExperimentLoads) {
  // Planned from an empty folder: run roots are relative to the working directory.
  test::ScratchDir dir("shipped_sweeps");
  const fs::path previous = fs::current_path();
  fs::current_path(dir.path());
  int count = 0;
  for (const auto& entry : fs::directory_iterator(test::source_dir() / "experiments")) {
    if (entry.path().extension() != ".yaml") continue;
    EXPECT_EQ(error_of(entry.path()), "") << entry.path();
    EXPECT_FALSE(plan_sweep(load_sweep(entry.path()), {}).empty());
    ++count;
  }
  fs::current_path(previous);
  EXPECT_GE(count, 8);  // Tables 1-4, tiny and paper-size
}

}  // namespace
}  // namespace ms::experiment
