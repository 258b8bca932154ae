// How the binary's threads and allocations behave (process_policy.cpp says why).
#pragma once
#include <cstdint>

#include "src/model/nn/precision_options.h"

namespace ms::cli {

// Remembers the command line, for starting the binary again; main() calls it first.
void remember_command_line(char** argv);

// Sets LibTorch's intra-op and OpenBLAS's thread counts. With more than one thread, the
// binary first starts itself again with OMP_WAIT_POLICY=PASSIVE and, in bfloat16,
// GOMP_SPINCOUNT=10000 (libgomp reads them once, when it loads, before main()), where
// they are unset; a variable the user set stands.
void configure_command_threads(int64_t threads, int64_t blas_threads, model::Precision precision);

}  // namespace ms::cli
