#include "src/kernels/kernel_team.h"

#include <ATen/Parallel.h>
#include <ATen/core/Tensor.h>
#include <c10/core/GradMode.h>

#include <algorithm>
#include <atomic>
#include <cstdint>
#include <exception>
#include <memory>
#include <thread>

#include "src/kernels/few_row_matmul.h"
#include "src/kernels/kernel_choice.h"
#include "src/model/nn/precision.h"

#if defined(_OPENMP)
#include <omp.h>
#endif
#if defined(__x86_64__)
#include <immintrin.h>
#endif

namespace ms::kernels {

namespace {

std::atomic<int64_t> kernels_handed_out{0}, chunks_taken_over{0};

#if defined(_OPENMP)
void pause() {
#if defined(__x86_64__)
  _mm_pause();
#endif
}

// Spins until done(). Spinning costs nothing while the thread waited for runs on a core
// of its own; past 1,024 pauses it yields the core between checks, in case that thread
// waits for it: two 2-thread streams on 2 cores stalled when it yielded only after 2^15
// pauses (docs/performance.md, "Threads").
template <typename Done>
void spin_until(const Done& done) {
  for (uint32_t spins = 0; !done(); ++spins) spins < (1u << 10) ? pause() : std::this_thread::yield();
}

// The region's threads: member 0 (the leader, the caller) hands out the chunks of a
// kernel, one a member, by moving `generation`. A chunk runs once, on whoever claims it
// first for that generation: its member, or the leader after its own chunk where the
// member has not claimed it within 128 pauses: its thread is not running,
// because the threads outnumber the free cores or the scheduler put it on the leader's
// core. The leader writes a job's fields before moving `generation` (release); a member
// reads them only after claiming a chunk of that generation, which cannot happen once the
// leader has moved on, and the leader reads them again only after every claimed chunk is
// counted out of `busy` (acquire). So the fields need no lock.
class Team {
 public:
  void set_members(int members) {
    members_ = members;
    claims_ = std::make_unique<Claim[]>(static_cast<size_t>(members));
  }

  void hand_out(int64_t begin, int64_t end, int64_t grain, const std::function<void(int64_t, int64_t)>& f) {
    const int64_t tasks = std::min<int64_t>(members_, (end - begin + grain - 1) / grain);
    const uint64_t generation = generation_.load(std::memory_order_relaxed) + 1;
    job_ = &f;
    begin_ = begin;
    end_ = end;
    chunk_ = (end - begin + tasks - 1) / tasks;
    for (int64_t member = tasks; member < members_; ++member)  // no chunk this time
      claims_[member].generation.store(generation, std::memory_order_relaxed);
    busy_.store(static_cast<int>(tasks) - 1, std::memory_order_relaxed);
    generation_.store(generation, std::memory_order_release);
    ++handed_out_;
    run_chunk(0);
    for (int member = 1; member < tasks; ++member) {
      for (int spins = 0; spins < 128 && !claimed(member, generation); ++spins) pause();
      if (claim(member, generation)) {
        run_chunk(member);
        busy_.fetch_sub(1, std::memory_order_relaxed);
        ++taken_over_;
      }
    }
    spin_until([&] { return busy_.load(std::memory_order_acquire) == 0; });
    if (error_) {
      const std::exception_ptr error = error_;
      error_ = nullptr;
      failed_.clear();
      std::rethrow_exception(error);
    }
  }

  // Member `member`'s loop until close().
  void serve(int member) {
    uint64_t seen = 0;
    for (;;) {
      uint64_t now = seen;
      spin_until([&] { return (now = generation_.load(std::memory_order_acquire)) != seen; });
      seen = now;
      if (closing_.load(std::memory_order_relaxed)) return;
      if (!claim(member, seen)) continue;  // the leader ran it, or `seen` is already past
      run_chunk(member);
      busy_.fetch_sub(1, std::memory_order_release);
    }
  }

  void close() {
    closing_.store(true, std::memory_order_relaxed);
    generation_.fetch_add(1, std::memory_order_release);
    kernels_handed_out.fetch_add(handed_out_, std::memory_order_relaxed);
    chunks_taken_over.fetch_add(taken_over_, std::memory_order_relaxed);
  }

 private:
  // The last generation whose chunk of this member someone claimed; it only grows.
  struct alignas(64) Claim {
    std::atomic<uint64_t> generation{0};
  };

  bool claimed(int member, uint64_t generation) const {
    return claims_[member].generation.load(std::memory_order_relaxed) >= generation;
  }

  // Whether this call claimed member `member`'s chunk of `generation`, the current one
  // or, for a member that woke late, an earlier one, which every chunk already has.
  bool claim(int member, uint64_t generation) {
    uint64_t last = claims_[member].generation.load(std::memory_order_relaxed);
    while (last < generation)
      if (claims_[member].generation.compare_exchange_weak(last, generation, std::memory_order_relaxed)) return true;
    return false;
  }

  void run_chunk(int member) {
    const int64_t first = begin_ + member * chunk_;
    if (first >= end_) return;
    try {
      (*job_)(first, std::min(end_, first + chunk_));
    } catch (...) {
      if (!failed_.test_and_set()) error_ = std::current_exception();
    }
  }

  int members_ = 1;
  std::unique_ptr<Claim[]> claims_;
  std::atomic<uint64_t> generation_{0};
  std::atomic<int> busy_{0};
  const std::function<void(int64_t, int64_t)>* job_ = nullptr;
  int64_t begin_ = 0, end_ = 0, chunk_ = 1;
  int64_t handed_out_ = 0, taken_over_ = 0;  // the leader's counts, published at close()
  std::atomic<bool> closing_{false};
  std::atomic_flag failed_ = ATOMIC_FLAG_INIT;  // the first error of a job is kept
  std::exception_ptr error_;
};

thread_local Team* open_team = nullptr;  // the team this thread leads, while it runs a span
#endif

}  // namespace

void run_with_kernel_team(const std::function<void()>& span) {
#if defined(_OPENMP)
  if (open_team || at::in_parallel_region() || at::get_num_threads() < 2) return span();
  // No num_threads clause, as in LibTorch's own regions: the team has its thread count.
  Team team;
  std::exception_ptr error;
#pragma omp parallel
  {
    const int member = omp_get_thread_num();
    if (member == 0) team.set_members(omp_get_num_threads());
#pragma omp barrier
    if (member == 0) {
      open_team = &team;
      try {
        span();
      } catch (...) {
        error = std::current_exception();
      }
      open_team = nullptr;
      team.close();
    } else {
      team.serve(member);
    }
  }
  if (error) std::rethrow_exception(error);
#else
  span();
#endif
}

void run_few_row_work(const at::Tensor& states, int64_t rows, const std::function<void()>& work) {
  // Packed weights serve forward passes that record no gradient (cpu_backend.h); where
  // the few-row products cannot run, a team would only leave LibTorch's operators one thread.
  if (!c10::GradMode::is_enabled() && states.is_cpu() && rows <= FewRowMatmul::kMaxRows &&
      kernel_support().few_row_kernels && model::products_in_bfloat16(states))
    run_with_kernel_team(work);
  else
    work();
}

void kernel_parallel_for(int64_t begin, int64_t end, int64_t grain, const std::function<void(int64_t, int64_t)>& f) {
#if defined(_OPENMP)
  if (open_team) {
    const int64_t at_least = std::max<int64_t>(grain, 1);
    if (end - begin > at_least) return open_team->hand_out(begin, end, at_least, f);
    if (begin < end) f(begin, end);
    return;
  }
#endif
  at::parallel_for(begin, end, grain, f);
}

bool kernels_split_over_threads() {
#if defined(_OPENMP)
  return true;
#else
  return false;
#endif
}

KernelTeamCounts kernel_team_counts() {
  return {kernels_handed_out.load(std::memory_order_relaxed), chunks_taken_over.load(std::memory_order_relaxed)};
}

}  // namespace ms::kernels
