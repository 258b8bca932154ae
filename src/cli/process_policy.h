// How the binary's threads and allocations behave (process_policy.cpp says why).
#pragma once
#include <cstdint>

namespace ms::cli {

// Remembers the command line, for starting the binary again; main() calls it first.
void remember_command_line(char** argv);

// Sets LibTorch's intra-op and OpenBLAS's thread counts. With more than one thread and
// OMP_WAIT_POLICY unset, the binary first starts itself again with
// OMP_WAIT_POLICY=PASSIVE (libgomp reads it once, when it loads, before main()); a
// variable the user set stands.
void configure_command_threads(int64_t threads, int64_t blas_threads);

}  // namespace ms::cli
