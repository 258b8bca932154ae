// `bench train|stream|eval --profile FILE`: LibTorch's profiler over the benchmark's steps,
// written as one table of every operator and input shapes it ran. Self time is an
// operator's time less that of the operators it called. The table ranks by calls × the
// median self time, not the sum: the profiler's own bookkeeping stalls single calls by
// far more than they take, and a sum then ranks an operator by its one unlucky call.
// Products on packed weights
// (kernels/onednn_kernels.h) run outside LibTorch's dispatcher and are not listed;
// `ONEDNN_VERBOSE=1` times those.
#pragma once
#include <string>

namespace ms::bench {

class OperatorProfile {
 public:
  // Profiling from now, when `path` is not empty (its folder must exist: checked now).
  explicit OperatorProfile(std::string path);
  ~OperatorProfile();
  OperatorProfile(const OperatorProfile&) = delete;
  OperatorProfile& operator=(const OperatorProfile&) = delete;
  // Stops profiling and writes the table (tab-separated, one header line), `per` naming
  // what its per-unit columns divide by ("step", "instruction") and `units` their count.
  void write(const std::string& per, double units);

 private:
  std::string path_;
  bool active_ = false;
};

}  // namespace ms::bench
