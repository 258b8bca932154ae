// libFuzzer's entry points for the one target linked beside this file (fuzz_input.h).
#include <cstdio>
#include <cstdlib>

#include "tests/fuzz/fuzz_input.h"

extern "C" int LLVMFuzzerInitialize(int*, char***) {
  if (ms::fuzz::targets().size() != 1) {
    std::fprintf(stderr, "fuzz_main: %zu targets linked, expected one\n", ms::fuzz::targets().size());
    std::abort();
  }
  // MS_FUZZ_WRITE_SEED=FILE: write the target's seed input and stop (tests/fuzz/make_corpus.sh).
  if (const char* seed = std::getenv("MS_FUZZ_WRITE_SEED")) {
    const auto writer = ms::fuzz::seed_writers().find(ms::fuzz::targets().begin()->first);
    if (writer == ms::fuzz::seed_writers().end()) {
      std::fprintf(stderr, "fuzz_main: this target writes no seed\n");
      std::exit(2);
    }
    writer->second(seed);
    std::exit(0);
  }
  return 0;
}

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  static const ms::fuzz::Target target = ms::fuzz::targets().begin()->second;
  return target(data, size);
}
