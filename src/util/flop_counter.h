// Floating-point work of the matrix products LibTorch runs while a FlopCounter lives,
// counted from the operators' shapes as they are dispatched (forward and backward):
// mm, addmm, bmm, baddbmm, convolution and convolution_backward. The benchmarks divide
// it by the measured matrix-product throughput to get a compute bound.
#pragma once
#include <cstdint>

namespace ms {

class FlopCounter {
 public:
  FlopCounter();  // one at a time per process
  ~FlopCounter();
  FlopCounter(const FlopCounter&) = delete;
  FlopCounter& operator=(const FlopCounter&) = delete;

  // 2 × multiply-adds counted so far (all threads).
  double flops() const;

 private:
  uint64_t handle_;
};

}  // namespace ms
