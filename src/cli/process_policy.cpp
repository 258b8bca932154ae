#include "src/cli/process_policy.h"

#include <unistd.h>

#include <cstdlib>

#include "src/util/runtime.h"

// Threads: with OMP_WAIT_POLICY unset, libgomp's idle threads spin on the cores that
// OpenBLAS's pool needs; `threads: 2` then halved training speed on 2 cores (the tiny
// mask stage ran 4.5 it/s with 2 threads against 9.5 it/s with 1). PASSIVE idles them,
// and libgomp reads the variable only when it loads: hence the restart.
//
// Memory: LibTorch's CPU tensors come from malloc. glibc serves blocks above 32 MiB (a
// paper-size tokenizer activation, 256 x 512 x 64 floats, is one) with fresh mmaps and
// unmaps them on free, so every training step faults the same pages in again and the
// kernel zeroes them: 16-18 % of a tokenizer step in `perf` (clear_page_erms). The binary
// links jemalloc instead, told here never to purge freed pages: they are reused by the
// next step. Resident memory then stays at the run's peak instead of dropping between
// steps. Measured with the tokenizer step of the paper config, 1 thread: 10.6 s per step with
// glibc, 7.2 s with this; jemalloc's default purging made it 34.7 s.
extern "C" {
// jemalloc reads this symbol at its first allocation (Debian builds it unprefixed).
const char* malloc_conf = "dirty_decay_ms:-1,muzzy_decay_ms:-1";
}

namespace ms::cli {

namespace {
char** command_line = nullptr;
}  // namespace

void remember_command_line(char** argv) { command_line = argv; }

void configure_command_threads(int64_t threads, int64_t blas_threads) {
  // Restarting costs a second load of LibTorch (0.65 s here): only where spinning threads
  // can exist at all.
  if ((threads > 1 || blas_threads > 1) && !std::getenv("OMP_WAIT_POLICY") && command_line) {
    ::setenv("OMP_WAIT_POLICY", "PASSIVE", 1);
    ::execv("/proc/self/exe", command_line);  // the same process (pid, signals, exit code), reloaded
  }
  configure_threads(threads, blas_threads);
}

}  // namespace ms::cli
