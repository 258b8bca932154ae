// src/model/kernel_team.h: inside a team, kernel_parallel_for splits a range as
// at::parallel_for does, over the team's threads; errors in a chunk or in the span come
// out where they were asked for and leave the team usable; LibTorch operators and nested
// teams run on the calling thread; without a team it is at::parallel_for.
#include "src/model/kernel_team.h"

#include <gtest/gtest.h>
#include <torch/torch.h>

#include <algorithm>
#include <mutex>
#include <set>
#include <stdexcept>
#include <thread>
#include <utility>
#include <vector>

namespace ms::model {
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
    run_with_kernel_team([&] { inside = split(begin, end, grain); });
    EXPECT_EQ(inside.chunks, outside.chunks) << begin << ".." << end << " grain " << grain;
    EXPECT_EQ(inside.threads.size(), inside.chunks.size()) << "one thread a chunk";
  }
  Split inside;
  run_with_kernel_team([&] { inside = split(0, 16, 2); });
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
  run_with_kernel_team([&] { after = split(0, 4, 1); });
  EXPECT_EQ(after.threads.size(), 2u);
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
}  // namespace ms::model
