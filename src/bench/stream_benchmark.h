// `bench stream`'s measurement: streaming latency of paper-size models at random weights
// against the compute bound (the floating-point work from an instruction to its first
// frame over the measured matrix-product throughput; docs/performance.md).
#pragma once
#include <c10/core/Device.h>
#include <nlohmann/json.hpp>

#include <cstdint>
#include <string>

#include "train/run_config.h"

namespace ms::bench {

struct StreamBenchmarkOptions {
  int64_t instructions = 50;  // timed, after one untimed
  double seconds = 3;         // motion per instruction
  std::string profile;        // LibTorch's operator profile of the timed instructions; "" for none
};

// Streams the instructions through one MotionStream of `c`'s sizes at random weights on
// `device`, in `c.precision` (already fitted to the device) and on the threads the caller
// set, and returns every latency, their medians, the first frame's parts, the compute
// bound and the kernel team's counts: the JSON `bench stream` prints.
nlohmann::json benchmark_stream(const train::RunConfig& c, const c10::Device& device,
                                const StreamBenchmarkOptions& options);

}  // namespace ms::bench
