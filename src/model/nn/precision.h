// Numeric precision of the models' computation. `bfloat16` runs the forward passes under
// autocast (PyTorch's automatic mixed precision, torch.autocast): matrix products and
// convolutions run in bfloat16 on the matrix units, and their results stay bfloat16
// through elementwise operations until they meet a float32 tensor. The weights,
// their gradients and the optimiser state stay float32 (master weights), and the work
// whose rounding matters stays float32 by construction: the RVQ's codebook distances and
// EMA statistics (Float32Scope), losses (autocast's float32 list), softmax statistics
// (computed with a float32 result) and layer norms (model/nn/layer_norm.h).
#pragma once
#include <c10/core/Device.h>

#include <cstdint>
#include <string>

#include "src/model/nn/precision_options.h"

namespace at {
class Tensor;
}

namespace ms::model {

// `x` in float32 when it is bfloat16 or float16 (what autocast produced), else as it is:
// the entry of a float32 island that also keeps a float64 model float64.
at::Tensor at_least_float32(const at::Tensor& x);

std::string precision_name(Precision precision);

// Whether a product of `input` (with float32 or bfloat16 weights) runs in bfloat16 here:
// `input` is bfloat16, or autocast to bfloat16 is on for its device type.
bool products_in_bfloat16(const at::Tensor& input);

// Whether `device` multiplies bfloat16 faster than float32: a CPU with AVX-512 BF16 or
// AMX (flags of /proc/cpuinfo), a CUDA device of compute capability 8.0 or later.
bool has_fast_bfloat16(const c10::Device& device);
// The flags test on the text of /proc/cpuinfo.
bool cpuinfo_has_fast_bfloat16(const std::string& cpuinfo);
// `requested`, or float32 with a warning naming the device when it has no fast bfloat16.
Precision usable_precision(Precision requested, const c10::Device& device);

// Autocast to `precision` for `device`'s type while it lives (nothing for float32). The
// outermost scope's end drops the bfloat16 copies of the weights autocast caches, so a
// scope must not outlive a change of the weights: one per forward pass in training.
class PrecisionScope {
 public:
  PrecisionScope(Precision precision, const c10::Device& device);
  ~PrecisionScope();
  PrecisionScope(const PrecisionScope&) = delete;
  PrecisionScope& operator=(const PrecisionScope&) = delete;

 private:
  bool active_ = false;
  bool cuda_ = false;
  bool was_enabled_ = false;
  int8_t was_dtype_ = 0;  // c10::ScalarType, kept out of this header
};

// Autocast off while it lives: a float32 island inside a bfloat16 forward pass.
class Float32Scope {
 public:
  Float32Scope();
  ~Float32Scope();
  Float32Scope(const Float32Scope&) = delete;
  Float32Scope& operator=(const Float32Scope&) = delete;

 private:
  bool cpu_was_enabled_, cuda_was_enabled_;
};

}  // namespace ms::model
