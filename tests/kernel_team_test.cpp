// src/kernels/kernel_team.h: inside a team, kernel_parallel_for splits a range as
// at::parallel_for does, over the team's threads; errors in a chunk or in the span come
// out where they were asked for and leave the team usable; LibTorch operators and nested
// teams run on the calling thread; the caller runs the chunks of a thread that is not
// running, each once; without a team it is at::parallel_for.
#include "src/kernels/kernel_team.h"

#include <gtest/gtest.h>
#include <torch/torch.h>

#include <sched.h>

#include <algorithm>
#include <atomic>
#include <filesystem>
#include <mutex>
#include <set>
#include <stdexcept>
#include <thread>
#include <utility>
#include <vector>

namespace ms::kernels {
namespace {

using Chunks = std::vector<std::pair<int64_t, int64_t>>;

// The chunks f is called with, sorted, and the threads that ran them.
struct Split {
  Chunks chunks;
  std::set<std::thread::id> threads;
};

Split split(int64_t begin, int64_t end, int64_t grain) {
  Split s;
  std::mutex mutex;
  kernel_parallel_for(begin, end, grain, [&](int64_t b, int64_t e) {
    std::lock_guard<std::mutex> lock(mutex);
    s.chunks.emplace_back(b, e);
    s.threads.insert(std::this_thread::get_id());
  });
  std::sort(s.chunks.begin(), s.chunks.end());
  return s;
}

// split() inside a team, again until every chunk ran on a thread of its own: the caller
// runs the chunk of a thread that claims it late (say, one the scheduler has put off
// the core under a parallel ctest), so one split alone need not show the team.
Split split_over_team(int64_t begin, int64_t end, int64_t grain) {
  Split s;
  for (int attempt = 0; attempt < 100000 && (attempt == 0 || s.threads.size() < s.chunks.size()); ++attempt)
    s = split(begin, end, grain);
  return s;
}

// Every thread of this process, and those it starts, on one CPU until destruction (then
// back on the CPUs this thread had): a team's second thread runs only when the caller
// yields its core. pinned() is false where the system refuses.
class AllThreadsOnOneCpu {
 public:
  AllThreadsOnOneCpu() {
    if (sched_getaffinity(0, sizeof(cpus_), &cpus_) != 0) return;
    cpu_set_t one;
    CPU_ZERO(&one);
    for (int cpu = 0; cpu < CPU_SETSIZE; ++cpu)
      if (CPU_ISSET(cpu, &cpus_)) {
        CPU_SET(cpu, &one);
        break;
      }
    pinned_ = set_all(one);
  }
  ~AllThreadsOnOneCpu() { set_all(cpus_); }
  bool pinned() const { return pinned_; }

 private:
  static bool set_all(const cpu_set_t& cpus) {
    bool all = true;
    for (const auto& task : std::filesystem::directory_iterator("/proc/self/task"))
      all &= sched_setaffinity(std::stoi(task.path().filename().string()), sizeof(cpus), &cpus) == 0;
    return all;
  }
  cpu_set_t cpus_{};
  bool pinned_ = false;
};

class KernelTeam : public ::testing::Test {
 protected:
  void SetUp() override {
    if (!kernels_split_over_threads()) GTEST_SKIP() << "kernel_team.cpp compiled without OpenMP";
    threads_ = at::get_num_threads();
    at::set_num_threads(2);
  }
  void TearDown() override {
    if (threads_ > 0) at::set_num_threads(threads_);
  }
  int threads_ = 0;
};

TEST_F(KernelTeam, SplitsAsParallelForDoesOverItsThreads) {
  for (const auto& [begin, end, grain] : std::vector<std::tuple<int64_t, int64_t, int64_t>>{
           {0, 16, 2}, {3, 10, 1}, {0, 5, 16}, {0, 1, 0}, {7, 7, 1}, {0, 33, 16}}) {
    const Split outside = split(begin, end, grain);
    Split inside;
    run_with_kernel_team([&] { inside = split_over_team(begin, end, grain); });
    EXPECT_EQ(inside.chunks, outside.chunks) << begin << ".." << end << " grain " << grain;
    EXPECT_EQ(inside.threads.size(), inside.chunks.size()) << "one thread a chunk";
  }
  Split inside;
  run_with_kernel_team([&] { inside = split_over_team(0, 16, 2); });
  EXPECT_EQ(inside.chunks, (Chunks{{0, 8}, {8, 16}}));
  EXPECT_EQ(inside.threads.size(), 2u);
  EXPECT_EQ(inside.threads.count(std::this_thread::get_id()), 1u);  // the caller takes the first
}

TEST_F(KernelTeam, ErrorsComeOutWhereTheyHappenAndTheTeamGoesOn) {
  run_with_kernel_team([&] {
    // The second chunk is the other thread's.
    EXPECT_THROW(kernel_parallel_for(0, 2, 1, [](int64_t b, int64_t) { if (b == 1) throw std::runtime_error("chunk"); }),
                 std::runtime_error);
    EXPECT_THROW(kernel_parallel_for(0, 2, 1, [](int64_t b, int64_t) { if (b == 0) throw std::runtime_error("chunk"); }),
                 std::runtime_error);
    EXPECT_EQ(split(0, 16, 2).chunks, (Chunks{{0, 8}, {8, 16}}));
  });
  EXPECT_THROW(run_with_kernel_team([] { throw std::invalid_argument("span"); }), std::invalid_argument);
  Split after;
  run_with_kernel_team([&] { after = split_over_team(0, 4, 1); });
  EXPECT_EQ(after.threads.size(), 2u);
}

TEST_F(KernelTeam, TheCallerRunsTheChunksOfAThreadThatIsNotRunningEachOnce) {
  const KernelTeamCounts before = kernel_team_counts();
  constexpr int kKernels = 500;
  constexpr int64_t kRange = 64;
  std::vector<std::atomic<int>> runs(kRange);
  int wrong = 0;
  {
    const AllThreadsOnOneCpu one_cpu;
    if (!one_cpu.pinned()) GTEST_SKIP() << "sched_setaffinity refused";
    run_with_kernel_team([&] {
      for (int kernel = 0; kernel < kKernels; ++kernel) {
        for (auto& r : runs) r = 0;
        kernel_parallel_for(0, kRange, 1, [&](int64_t b, int64_t e) {
          for (int64_t i = b; i < e; ++i) ++runs[static_cast<size_t>(i)];
        });
        wrong += std::count_if(runs.begin(), runs.end(), [](const std::atomic<int>& r) { return r != 1; }) > 0;
      }
    });
  }
  EXPECT_EQ(wrong, 0) << "kernels with an index run twice or never";
  const KernelTeamCounts after = kernel_team_counts();
  EXPECT_EQ(after.kernels_split - before.kernels_split, kKernels);
  // The second thread shares the caller's core: most of its chunks find it off the core.
  EXPECT_GT(after.chunks_taken_over - before.chunks_taken_over, kKernels / 2);
  EXPECT_LE(after.chunks_taken_over - before.chunks_taken_over, kKernels);
}

TEST_F(KernelTeam, LibTorchAndNestedTeamsRunOnTheCallingThread) {
  torch::manual_seed(2);
  const torch::Tensor a = torch::randn({300, 200}), b = torch::randn({200, 100});
  const torch::Tensor expected = torch::matmul(a, b);
  torch::Tensor product;
  Split nested;
  run_with_kernel_team([&] {
    EXPECT_TRUE(at::in_parallel_region());  // LibTorch's own operators do not split
    product = torch::matmul(a, b);
    run_with_kernel_team([&] { nested = split(0, 16, 2); });
  });
  EXPECT_TRUE(torch::allclose(product, expected, 1e-5, 1e-5));
  EXPECT_EQ(nested.chunks, (Chunks{{0, 8}, {8, 16}}));  // the open team's
  at::set_num_threads(1);
  Split alone;
  run_with_kernel_team([&] { alone = split(0, 16, 2); });
  EXPECT_EQ(alone.chunks, (Chunks{{0, 16}}));
}

}  // namespace
}  // namespace ms::kernels
