#include "src/cli/process_policy.h"

#include <dlfcn.h>
#include <unistd.h>

#include <cstdlib>

#include "src/util/compute_settings.h"

// Threads: with OMP_WAIT_POLICY unset, libgomp's idle threads spin on the cores that
// OpenBLAS's pool needs, and `threads: 2` ran slower than 1. PASSIVE idles them, and
// libgomp reads the variable only when it loads: hence the restart.
// But a passive worker sleeps after every parallel region, and waking it costs more than
// splitting a small product saves. In bfloat16 the products run on oneDNN or the few-row
// kernels inside libgomp's threads and OpenBLAS's pool has little to do, so there the
// workers first spin for GOMP_SPINCOUNT rounds (about 0.1 ms). In float32 the spin pays
// only where OpenBLAS runs on libgomp's threads too (its OpenMP build, which the binaries
// load by RPATH): OpenBLAS's own pthread pool needs the cores the spinning workers would
// take (docs/performance.md, "Threads").
//
// Memory: LibTorch's CPU tensors come from malloc. glibc serves blocks above 32 MiB (a
// paper-size tokenizer activation, 256 x 512 x 64 floats, is one) with fresh mmaps and
// unmaps them on free, so every training step faults the same pages in again and the
// kernel zeroes them. The binary links jemalloc instead, told here never to purge freed
// pages: they are reused by the next step. Resident memory then stays at the run's peak
// instead of dropping between steps; jemalloc's default purging was slower than glibc.
// Kept pages are reused only if jemalloc may split a large free extent for a small
// request, which by default it refuses beyond 64 times the request
// (lg_extent_max_active_fit: 6). Double-round tokenizer training, whose head and tail
// lengths change every step, then mapped fresh pages each step and grew without bound
// while what it had allocated stayed small; allowing splits up to 2^16 times the request
// holds it flat (docs/training.md, "Memory"; BenchCli.DoubleRoundTrainingHoldsItsMemory).
extern "C" {
// jemalloc reads this symbol at its first allocation (Debian builds it unprefixed); a
// MALLOC_CONF in the environment overrides it option by option.
const char* malloc_conf = "dirty_decay_ms:-1,muzzy_decay_ms:-1,lg_extent_max_active_fit:16";
}

namespace ms::cli {

namespace {
char** command_line = nullptr;

// Whether the loaded OpenBLAS runs its products on OpenMP's threads (openblas_get_parallel:
// 0 single-threaded, 1 its own pthreads, 2 OpenMP). False without OpenBLAS.
bool blas_runs_on_openmp() {
  using GetParallel = int (*)();
  const auto get = reinterpret_cast<GetParallel>(dlsym(RTLD_DEFAULT, "openblas_get_parallel"));
  return get && get() == 2;
}
}  // namespace

void remember_command_line(char** argv) { command_line = argv; }

void configure_command_threads(int64_t threads, int64_t blas_threads, model::Precision precision) {
  // Restarting costs a second load of LibTorch: only where idle threads
  // can exist at all, and only for a variable the user left unset.
  if ((threads > 1 || blas_threads > 1) && command_line) {
    const bool set_policy = !std::getenv("OMP_WAIT_POLICY");
    const bool set_spin =
        (precision == model::Precision::kBFloat16 || blas_runs_on_openmp()) && !std::getenv("GOMP_SPINCOUNT");
    if (set_policy) ::setenv("OMP_WAIT_POLICY", "PASSIVE", 1);
    if (set_spin) ::setenv("GOMP_SPINCOUNT", "10000", 1);
    if (set_policy || set_spin) ::execv("/proc/self/exe", command_line);  // the same process, reloaded
  }
  configure_threads(threads, blas_threads);
}

}  // namespace ms::cli
