// Threads for a span of small kernels. at::parallel_for opens an OpenMP parallel region
// for every kernel it splits (libgomp's fork and join, beyond the work), paid about 1,000
// times an instruction of streaming, whose products, attention and layer norms have a few
// dozen rows each. A kernel team opens one region for a whole span of such kernels (a
// decoding's passes, a text encoding, a streamed chunk's decoder): the calling thread runs
// the span, the region's other threads wait spinning for the chunks of kernels it hands
// them, a hand-off far cheaper than a fork and join (`bench stream` counts them). The
// caller runs a chunk itself where its thread has not claimed it within 128 pauses, so a
// thread that is not running (more threads than free cores, or one the scheduler woke on
// the caller's core) delays a kernel by that much, not by a time slice (docs/performance.md, "Threads").
#pragma once
#include <cstdint>
#include <functional>

namespace at {
class Tensor;
}

namespace ms::kernels {

// Runs `span` on the calling thread, with a team of LibTorch's intra-op thread count open
// to kernel_parallel_for while it runs. Within it every LibTorch operator runs on the
// calling thread alone (the others are serving the team), so open one only around work
// made of the project's own kernels (few_row_matmul.h, few_row_attention.h, the one-pass
// layer norm) and small operators. Just runs `span` with one thread, inside a parallel
// region, inside another team, or in a build without OpenMP. Exceptions propagate.
void run_with_kernel_team(const std::function<void()>& span);

// Runs `work` on a kernel team where every product in it takes the few-row kernels: at
// most FewRowMatmul::kMaxRows `rows`, where they run (kernel_support()), in bfloat16, recording
// no gradient (`states` is one of the work's float32 tensors, for its device and
// autocast). Else runs it as it is: larger products run on oneDNN or LibTorch, which
// would take one thread inside a team.
void run_few_row_work(const at::Tensor& states, int64_t rows, const std::function<void()>& work);

// f over chunks of [begin, end), as at::parallel_for splits them (split only beyond
// `grain` iterations): on the calling thread's open team, else through at::parallel_for.
void kernel_parallel_for(int64_t begin, int64_t end, int64_t grain, const std::function<void(int64_t, int64_t)>& f);

// Whether kernel_parallel_for splits work over threads at all: at::parallel_for and the
// team run on one thread in a file compiled without OpenMP (CMakeLists.txt compiles
// kernel_team.cpp with it under GCC).
bool kernels_split_over_threads();

// Counted over the process, for the teams closed so far: the kernels they split, and the
// chunks a caller ran for a thread that had not claimed them in time. Many taken over
// means the team's threads do not have cores of their own.
struct KernelTeamCounts {
  int64_t kernels_split = 0;
  int64_t chunks_taken_over = 0;
};
KernelTeamCounts kernel_team_counts();

}  // namespace ms::kernels
