// Multi-process jobs (train/distributed.h, `motionstream launch`): where a process stands
// from the launcher's environment, the choice of process group, averaging over c10d's
// Gloo process group in real processes (this test binary started again as the ranks), a
// dead and a hung rank, launch, and data-parallel training through the CLI: 2 ranks
// against 1 rank accumulating 2 micro-batches (tokenizer and mask transformer), a killed
// rank, and a resume on another number of ranks.
#include "train/distributed.h"

#include <sys/wait.h>

#include <signal.h>

#include <chrono>
#include <cstdio>
#include <fstream>
#include <map>
#include <thread>

#include "src/util/error.h"
#include "src/util/ports.h"
#include "tests/expect_error.h"
#include "tests/humanml3d_fixture.h"

namespace ms::train {
namespace {

namespace fs = std::filesystem;

// Sets environment variables for a scope, restoring the old values after.
class Environment {
 public:
  explicit Environment(const std::vector<std::pair<std::string, std::string>>& values) {
    for (const char* name : {"RANK", "WORLD_SIZE", "LOCAL_RANK", "MASTER_ADDR", "MASTER_PORT", "SLURM_PROCID",
                             "SLURM_NTASKS", "SLURM_LOCALID", "SLURM_JOB_NODELIST", "MS_STORE_FILE"}) {
      if (const char* v = std::getenv(name)) saved_.emplace_back(name, v);
      unsetenv(name);
    }
    for (const auto& [name, value] : values) setenv(name.c_str(), value.c_str(), 1);
    set_ = values;
  }
  ~Environment() {
    for (const auto& [name, value] : set_) unsetenv(name.c_str());
    for (const auto& [name, value] : saved_) setenv(name.c_str(), value.c_str(), 1);
  }

 private:
  std::vector<std::pair<std::string, std::string>> saved_, set_;
};

TEST(Distributed, RendezvousFromTorchrunOrSlurmVariables) {
  {
    const Environment env({{"RANK", "1"}, {"WORLD_SIZE", "4"}, {"LOCAL_RANK", "1"}, {"MASTER_ADDR", "node7"},
                           {"MASTER_PORT", "29611"}});
    const Rendezvous r = rendezvous_from_environment();
    EXPECT_EQ(r.rank, 1);
    EXPECT_EQ(r.world_size, 4);
    EXPECT_EQ(r.local_rank, 1);
    EXPECT_EQ(r.master_addr, "node7");
    EXPECT_EQ(r.port, 29611);
  }
  {
    const Environment env({{"SLURM_PROCID", "5"}, {"SLURM_NTASKS", "8"}, {"SLURM_LOCALID", "1"},
                           {"SLURM_JOB_NODELIST", "gpu[03-05,09],cpu1"}});
    const Rendezvous r = rendezvous_from_environment();
    EXPECT_EQ(r.rank, 5);
    EXPECT_EQ(r.world_size, 8);
    EXPECT_EQ(r.local_rank, 1);
    EXPECT_EQ(r.master_addr, "gpu03");
    EXPECT_EQ(r.port, 29500);
  }
  {
    const Environment env({});
    EXPECT_EQ(rendezvous_from_environment().world_size, 1);
  }
  {
    const Environment env({{"RANK", "4"}, {"WORLD_SIZE", "4"}});
    EXPECT_NE(test::error_of<UsageError>([] { rendezvous_from_environment(); }).find("RANK='4': expected an integer in [0, 3]"),
              std::string::npos);
  }
  {
    const Environment env({{"WORLD_SIZE", "2"}, {"LOCAL_RANK", "0"}});
    EXPECT_NE(test::error_of<UsageError>([] { rendezvous_from_environment(); }).find("RANK is not"), std::string::npos);
  }
  EXPECT_EQ(first_slurm_host("node17"), "node17");
  EXPECT_EQ(first_slurm_host("a-b[1-2]"), "a-b1");
  EXPECT_NE(test::error_of<UsageError>([] { first_slurm_host(""); }).find("no host"), std::string::npos);
}

// Under torchrun every process of a node sees all its GPUs and takes its local rank's;
// under srun --gpus-per-task=1 each sees only its own, which is device 0.
TEST(Distributed, EachProcessOfANodeGetsAGpuOfItsOwn) {
  EXPECT_EQ(gpu_of_local_rank(0, 4), 0);
  EXPECT_EQ(gpu_of_local_rank(3, 4), 3);
  EXPECT_EQ(gpu_of_local_rank(3, 1), 0);
  const std::string error = test::error_of<UsageError>([] { gpu_of_local_rank(2, 2); });
  EXPECT_NE(error.find("local rank 2"), std::string::npos) << error;
  EXPECT_NE(error.find("sees 2 CUDA devices"), std::string::npos) << error;
}

// distributed.backend: NCCL only for CUDA devices and only where the build has it, Gloo
// everywhere else; a wrong choice says why before any process group is made.
TEST(Distributed, TheBackendFollowsTheDeviceAndTheBuild) {
  const c10::Device cpu(c10::kCPU), gpu(c10::kCUDA, 1);
  EXPECT_EQ(resolve_backend("auto", cpu), "gloo");
  EXPECT_EQ(resolve_backend("gloo", gpu), "gloo");
  EXPECT_EQ(resolve_backend("auto", gpu), nccl_built() ? "nccl" : "gloo");
  const std::string on_cpu = test::error_of<UsageError>([&] { resolve_backend("nccl", cpu); });
  EXPECT_NE(on_cpu.find(nccl_built() ? "the device is cpu, and NCCL reduces CUDA tensors only" : "this build has no NCCL"),
            std::string::npos) << on_cpu;
  if (nccl_built()) EXPECT_EQ(resolve_backend("nccl", gpu), "nccl");
  else EXPECT_NE(test::error_of<UsageError>([&] { resolve_backend("nccl", gpu); }).find("no NCCL"), std::string::npos);
  EXPECT_NE(test::error_of<UsageError>([&] { resolve_backend("mpi", cpu); }).find("expected auto, gloo or nccl, got 'mpi'"),
            std::string::npos);
}

// A process group of one rank (a file store) sums in place and leaves each tensor on its
// device: Gloo on the CPU here, and NCCL on the GPU where the build and the machine have them.
void expect_one_rank_group_keeps_sums(const std::string& backend, const c10::Device& device) {
  test::ScratchDir dir("group_of_one_" + backend);
  Rendezvous alone;
  alone.store_file = (dir / "store").string();
  const auto collective = make_process_group_collective(alone, std::chrono::seconds(30), backend, device);
  std::vector<torch::Tensor> tensors = {torch::arange(6, torch::TensorOptions().device(device)).to(torch::kFloat),
                                        torch::full({2, 2}, 3.5, torch::TensorOptions().dtype(torch::kDouble).device(device))};
  collective->all_reduce_sum(tensors);
  collective->broadcast_from_first(tensors);
  EXPECT_EQ(collective->world_size(), 1);
  EXPECT_EQ(tensors[0].device(), device);
  EXPECT_TRUE(tensors[0].cpu().equal(torch::arange(6).to(torch::kFloat)));
  EXPECT_TRUE(tensors[1].cpu().equal(torch::full({2, 2}, 3.5, torch::kDouble)));
  EXPECT_EQ(collective->bytes_communicated(), 2 * (6 + 4) * 4);  // two calls, float32 buckets
}

TEST(Distributed, AGlooGroupOfOneRankSumsInPlace) { expect_one_rank_group_keeps_sums("gloo", c10::Device(c10::kCPU)); }

TEST(Distributed, ANcclGroupOfOneRankSumsOnTheGpu) {
  if (!nccl_built()) GTEST_SKIP() << "this build's LibTorch has no NCCL";
  if (!torch::cuda::is_available()) GTEST_SKIP() << "no CUDA device";
  expect_one_rank_group_keeps_sums("nccl", c10::Device(c10::kCUDA, 0));
}

// This test binary started again as one rank of `world`, running only the test named
// `test` with MS_TEST_RANK set; returns its pid.
pid_t start_rank(const std::string& test, int rank, int world, const fs::path& store, const fs::path& out) {
  return test::spawn({fs::read_symlink("/proc/self/exe").string(), "--gtest_filter=" + test},
               {{"RANK", std::to_string(rank)}, {"WORLD_SIZE", std::to_string(world)}, {"MS_STORE_FILE", store.string()},
                {"MS_TEST_RANK", std::to_string(rank)}, {"MS_TEST_OUT", out.string()}});
}

int wait_exit_code(pid_t pid) {
  int status = 0;
  waitpid(pid, &status, 0);
  return WIFEXITED(status) ? WEXITSTATUS(status) : -1;
}

// As a rank (MS_TEST_RANK set): averages tensors and writes them to MS_TEST_OUT. As the
// test: starts two ranks and checks what they wrote.
TEST(Distributed, TwoProcessesAverageTensorsThroughGloo) {
  if (const char* rank = std::getenv("MS_TEST_RANK")) {
    auto collective = make_collective(rendezvous_from_environment(), std::chrono::seconds(30));
    const double r = std::atoi(rank);
    // A small tensor, one of 5M elements (more than one bucket), an int-valued double.
    std::vector<torch::Tensor> tensors = {torch::full({3}, r + 1.0), torch::arange(5'000'000, torch::kFloat) * (r + 1.0),
                                          torch::full({2, 2}, 10.0 * r, torch::kDouble)};
    collective->all_reduce_mean(tensors);
    std::ofstream(std::getenv("MS_TEST_OUT")) << collective->rank() << " " << collective->world_size() << " "
                                               << tensors[0][0].item<double>() << " " << tensors[1][4'999'999].item<double>()
                                               << " " << tensors[2][1][1].item<double>() << "\n";
    return;
  }
  test::ScratchDir dir("distributed");
  const std::string name = "Distributed.TwoProcessesAverageTensorsThroughGloo";
  const pid_t a = start_rank(name, 0, 2, dir / "store", dir / "out0");
  const pid_t b = start_rank(name, 1, 2, dir / "store", dir / "out1");
  EXPECT_EQ(wait_exit_code(a), 0);
  EXPECT_EQ(wait_exit_code(b), 0);
  // Means: (1 + 2) / 2, 4999999 · 1.5, (0 + 10) / 2; every rank holds them.
  EXPECT_EQ(test::read_text(dir / "out0"), "0 2 1.5 7.5e+06 5\n");
  EXPECT_EQ(test::read_text(dir / "out1"), "1 2 1.5 7.5e+06 5\n");
}

// As a rank: one all-reduce, whose error (or "no error") goes to MS_TEST_OUT.
void write_all_reduce_outcome(Collective& collective) {
  std::vector<torch::Tensor> tensors = {torch::ones({4})};
  try {
    collective.all_reduce_mean(tensors);
    std::ofstream(std::getenv("MS_TEST_OUT")) << "no error\n";
  } catch (const DataError& e) {
    std::ofstream(std::getenv("MS_TEST_OUT")) << e.what() << "\n";
  }
}

// As the test: runs `test` as ranks 0 and 1 in `dir`; returns rank 0's outcome once it
// has exited (0) and the seconds that took, then stops rank 1.
std::pair<std::string, double> rank0_outcome(const std::string& test, const fs::path& dir, int rank1_exit) {
  const auto start = std::chrono::steady_clock::now();
  const pid_t a = start_rank(test, 0, 2, dir / "store", dir / "out0");
  const pid_t b = start_rank(test, 1, 2, dir / "store", dir / "out1");
  EXPECT_EQ(wait_exit_code(a), 0);
  const double seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
  ::kill(b, SIGKILL);
  EXPECT_EQ(wait_exit_code(b), rank1_exit);
  return {test::read_text(dir / "out0"), seconds};
}

// As rank 1: joins the group, takes part in one all-reduce, then dies. As rank 0: its next
// all-reduce must fail at once, naming rank 1. (Dying right after joining raced rank 0's
// own joining, which then failed instead of the all-reduce.) The timeout is long so that a
// rank started late on a loaded machine still joins; failing at once means well inside it.
TEST(Distributed, ADeadRankMakesTheOtherFailWithAClearError) {
  if (const char* rank = std::getenv("MS_TEST_RANK")) {
    auto collective = make_collective(rendezvous_from_environment(), std::chrono::seconds(30));
    std::vector<torch::Tensor> tensors = {torch::ones({4})};
    collective->all_reduce_mean(tensors);  // both get this far
    if (std::atoi(rank) == 1) std::_Exit(9);
    write_all_reduce_outcome(*collective);
    return;
  }
  test::ScratchDir dir("distributed_dead");
  const auto [out, seconds] = rank0_outcome("Distributed.ADeadRankMakesTheOtherFailWithAClearError", dir.path(), 9);
  EXPECT_LT(seconds, 25);
  EXPECT_NE(out.find("rank 0 of 2: all-reduce failed: rank 1 did not answer (it died or hangs"), std::string::npos) << out;
}

// As rank 1: joins the group, then hangs. As rank 0: its all-reduce must fail after the
// 3 s timeout, naming rank 1 and how far each got.
TEST(Distributed, AHungRankMakesTheOtherFailAfterTheTimeout) {
  if (const char* rank = std::getenv("MS_TEST_RANK")) {
    auto collective = make_collective(rendezvous_from_environment(), std::chrono::seconds(3));
    std::vector<torch::Tensor> tensors = {torch::ones({4})};
    collective->all_reduce_mean(tensors);  // both get this far
    if (std::atoi(rank) == 1) std::this_thread::sleep_for(std::chrono::seconds(60));
    write_all_reduce_outcome(*collective);
    return;
  }
  test::ScratchDir dir("distributed_hung");
  const auto [out, seconds] = rank0_outcome("Distributed.AHungRankMakesTheOtherFailAfterTheTimeout", dir.path(), -1);
  EXPECT_LT(seconds, 30);
  EXPECT_NE(out.find("rank 0 of 2: all-reduce failed: rank 1 did not answer (it died or hangs, at collective call 1; "
                     "this rank at 2); distributed.timeout 3 s"), std::string::npos) << out;
}

TEST(Distributed, LaunchStartsTheRanksAndStopsThemWhenOneFails) {
  const auto ok = test::run_cli("launch --nproc 2 -- sh -c 'echo rank $RANK of $WORLD_SIZE at $MASTER_ADDR:$MASTER_PORT'");
  EXPECT_EQ(ok.exit_code, 0) << ok.output;
  EXPECT_NE(ok.output.find("rank 0 of 2 at 127.0.0.1:"), std::string::npos) << ok.output;
  EXPECT_NE(ok.output.find("rank 1 of 2 at 127.0.0.1:"), std::string::npos) << ok.output;
  const auto start = std::chrono::steady_clock::now();
  const auto failed = test::run_cli("launch --nproc 2 --grace 2 -- sh -c '[ $RANK = 1 ] && exit 3; exec sleep 60'");
  EXPECT_EQ(failed.exit_code, 3) << failed.output;
  EXPECT_NE(failed.output.find("launch: rank 1 failed (exit code 3); stopping the other ranks"), std::string::npos)
      << failed.output;
  EXPECT_LT(std::chrono::steady_clock::now() - start, std::chrono::seconds(20));
  EXPECT_EQ(test::run_cli("launch --nproc 2").exit_code, 2);  // no command
}

// ------------------------------------------------------------------ data-parallel training

// The model tensors of a checkpoint, by name.
std::map<std::string, torch::Tensor> checkpoint_tensors(const fs::path& path) {
  torch::serialize::InputArchive archive;
  archive.load_from(path.string());
  c10::IValue model;
  archive.read("model", model);
  std::map<std::string, torch::Tensor> tensors;
  for (const auto& entry : model.toGenericDict()) tensors[entry.key().toStringRef()] = entry.value().toTensor();
  return tensors;
}

// The largest difference between two checkpoints' floating-point tensors, relative to
// the tensor's own scale; every name must be in both.
double largest_difference(const fs::path& a, const fs::path& b) {
  const auto x = checkpoint_tensors(a), y = checkpoint_tensors(b);
  EXPECT_EQ(x.size(), y.size());
  double largest = 0;
  for (const auto& [name, tensor] : x) {
    if (!y.count(name)) {
      ADD_FAILURE() << name << " is missing from " << b;
      continue;
    }
    if (!tensor.is_floating_point()) {
      EXPECT_TRUE(torch::equal(tensor, y.at(name))) << name;
      continue;
    }
    const double scale = std::max(1e-3, tensor.abs().max().item<double>());
    largest = std::max(largest, (tensor - y.at(name)).abs().max().item<double>() / scale);
  }
  return largest;
}

// A synthetic dataset and the options its small training runs share: dropout, quantizer
// dropout, code masking, double rounds and dead-code resets all on (the tiny config's).
class DataParallel : public ::testing::Test {
 protected:
  static void SetUpTestSuite() {
    dir_ = std::make_unique<test::ScratchDir>("data_parallel");
    const auto synth = test::run_cli("synth --out " + data() + " --clips 40 --sequences 0 --seed 7");
    ASSERT_EQ(synth.exit_code, 0) << synth.output;
  }
  static void TearDownTestSuite() { dir_.reset(); }
  static const test::ScratchDir& dir() { return *dir_; }
  static std::string data() { return (*dir_ / "synthetic").string(); }
  // `train STAGE` of `steps` steps at global batch 8 in RUN.
  static std::string train(const std::string& stage, const fs::path& run, int steps) {
    const std::string s = " --set train." + stage + ".";
    return "train " + stage + " --run-dir " + run.string() + " --set data.root=" + data() + s + "batch_size=8" + s +
           "steps=" + std::to_string(steps) + s + "warmup_steps=2" + s + "validate_every=0" + s + "log_every=2" + s +
           "checkpoint_every=5 --set distributed.timeout=20";
  }
  static fs::path step_checkpoint(const fs::path& run, const std::string& stage, int step) {
    char name[32];
    std::snprintf(name, sizeof name, "step_%08d.pt", step);
    return run / stage / "checkpoints" / name;
  }

 private:
  static std::unique_ptr<test::ScratchDir> dir_;
};
std::unique_ptr<test::ScratchDir> DataParallel::dir_;

// 2 ranks of batch 4 against 1 rank accumulating 2 micro-batches of 4; against 1 rank of
// batch 8 in one piece, which draws other random numbers and so differs.
void expect_two_ranks_equal_accumulation(const std::string& stage, const fs::path& two, const fs::path& one,
                                         const fs::path& whole, const std::string& command_two,
                                         const std::string& command_one, const std::string& command_whole) {
  const auto ranks = test::run_cli("launch --nproc 2 -- " + test::binary_path() + " " + command_two);
  ASSERT_EQ(ranks.exit_code, 0) << ranks.output;
  const auto accumulated = test::run_cli(command_one + " --set train." + stage + ".accumulation=2");
  ASSERT_EQ(accumulated.exit_code, 0) << accumulated.output;
  const auto in_one_piece = test::run_cli(command_whole);
  ASSERT_EQ(in_one_piece.exit_code, 0) << in_one_piece.output;
  const double same = largest_difference(two, one), other = largest_difference(two, whole);
  std::cout << "[ " << stage << " ] 2 ranks vs 1 rank x 2 micro-batches: " << same
            << "; vs 1 rank in one piece: " << other << "\n";
  EXPECT_LT(same, 1e-5);
  EXPECT_GT(other, 1e-3);
}

TEST_F(DataParallel, TokenizerOnTwoRanksEqualsOneRankAccumulatingTwoMicroBatches) {
  const fs::path two = dir() / "tok2", one = dir() / "tok1", whole = dir() / "tok_whole";
  expect_two_ranks_equal_accumulation("tokenizer", step_checkpoint(two, "tokenizer", 6),
                                      step_checkpoint(one, "tokenizer", 6), step_checkpoint(whole, "tokenizer", 6),
                                      train("tokenizer", two, 6), train("tokenizer", one, 6),
                                      train("tokenizer", whole, 6));
  // Only rank 0 wrote the log: one line per logged step.
  EXPECT_EQ(test::read_text(two / "tokenizer" / "metrics.jsonl").find("\"step\":2,"),
            test::read_text(two / "tokenizer" / "metrics.jsonl").rfind("\"step\":2,"));
}

TEST_F(DataParallel, MaskTransformerOnTwoRanksEqualsOneRankAccumulatingTwoMicroBatches) {
  // One tokenizer for all three runs, so they train on the same tokens.
  const fs::path tokenizer = dir() / "mask_tokenizer";
  const auto trained = test::run_cli(train("tokenizer", tokenizer, 2));
  ASSERT_EQ(trained.exit_code, 0) << trained.output;
  const fs::path two = dir() / "mask2", one = dir() / "mask1", whole = dir() / "mask_whole";
  for (const fs::path& run : {two, one, whole}) {
    fs::create_directories(run);
    fs::copy(tokenizer / "tokenizer", run / "tokenizer", fs::copy_options::recursive);
  }
  expect_two_ranks_equal_accumulation("mask", step_checkpoint(two, "mask", 4), step_checkpoint(one, "mask", 4),
                                      step_checkpoint(whole, "mask", 4), train("mask", two, 4), train("mask", one, 4),
                                      train("mask", whole, 4));
}

// The CLI started as rank `rank` of two, by hand (as a cluster's launcher would).
pid_t start_cli_rank(const std::string& args, int rank, int port, const fs::path& log) {
  return test::start_cli(args, log, {{"RANK", std::to_string(rank)}, {"WORLD_SIZE", "2"}, {"MASTER_ADDR", "127.0.0.1"},
                                     {"MASTER_PORT", std::to_string(port)}});
}

TEST_F(DataParallel, AKilledRankStopsTheOtherAndTheRunResumesOnOneRank) {
  const fs::path run = dir() / "killed", reference = dir() / "uninterrupted";
  const std::string command = train("tokenizer", run, 30);
  const int port = free_local_port();
  const pid_t rank0 = start_cli_rank(command, 0, port, dir() / "rank0.log");
  const pid_t rank1 = start_cli_rank(command, 1, port, dir() / "rank1.log");
  // Once the first checkpoint exists, rank 1 is killed without warning.
  const auto started = std::chrono::steady_clock::now();
  while (!fs::exists(step_checkpoint(run, "tokenizer", 5)) && std::chrono::steady_clock::now() - started < std::chrono::seconds(120))
    std::this_thread::sleep_for(std::chrono::milliseconds(20));
  ASSERT_TRUE(fs::exists(step_checkpoint(run, "tokenizer", 5))) << test::read_text(dir() / "rank0.log");
  ::kill(rank1, SIGKILL);
  const auto killed = std::chrono::steady_clock::now();
  EXPECT_EQ(wait_exit_code(rank1), -1);
  const int code = wait_exit_code(rank0);
  const auto stopped = std::chrono::steady_clock::now() - killed;
  const std::string log = test::read_text(dir() / "rank0.log");
  EXPECT_NE(code, 0) << log;
  EXPECT_LT(stopped, std::chrono::seconds(20 + 10)) << "within distributed.timeout";
  EXPECT_NE(log.find("rank 1 did not answer"), std::string::npos) << log;
  std::cout << "[ killed rank ] rank 0 stopped " << std::chrono::duration<double>(stopped).count() << " s after the kill: "
            << log.substr(log.find("rank 0 of 2")) << "\n";

  // Resumed on one rank accumulating two micro-batches: the same run as if never stopped.
  const auto resumed = test::run_cli(command + " --resume --set train.tokenizer.accumulation=2");
  ASSERT_EQ(resumed.exit_code, 0) << resumed.output;
  EXPECT_NE(resumed.output.find("finished at step 30"), std::string::npos) << resumed.output;
  const auto straight = test::run_cli(train("tokenizer", reference, 30) + " --set train.tokenizer.accumulation=2");
  ASSERT_EQ(straight.exit_code, 0) << straight.output;
  EXPECT_LT(largest_difference(step_checkpoint(run, "tokenizer", 30), step_checkpoint(reference, "tokenizer", 30)), 1e-4);
}

}  // namespace
}  // namespace ms::train
