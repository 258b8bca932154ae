#include "src/model/nn/precision.h"

#include <ATen/ATen.h>
#include <ATen/autocast_mode.h>
#include <ATen/detail/CUDAHooksInterface.h>
#include <spdlog/spdlog.h>

#include <fstream>
#include <regex>
#include <sstream>

#include "src/util/choice_names.h"
#include "src/util/libtorch_compat.h"

namespace ms::model {

at::Tensor at_least_float32(const at::Tensor& x) {
  const bool reduced = x.scalar_type() == at::kBFloat16 || x.scalar_type() == at::kHalf;
  return reduced ? x.to(at::kFloat) : x;
}

bool products_in_bfloat16(const at::Tensor& input) {
  if (input.scalar_type() == at::kBFloat16) return true;
  const c10::DeviceType device = input.is_cuda() ? c10::kCUDA : c10::kCPU;
  return compat::autocast_enabled(device) && compat::autocast_dtype(device) == at::kBFloat16;
}

std::string precision_name(Precision precision) {
  const std::string* name = choice_name(kPrecisions, precision);
  return name ? *name : "unknown";
}

bool cpuinfo_has_fast_bfloat16(const std::string& cpuinfo) {
  static const std::regex flag(R"((^|\s)(avx512_bf16|amx_bf16)(\s|$))");
  std::istringstream lines(cpuinfo);
  for (std::string line; std::getline(lines, line);)
    if (line.rfind("flags", 0) == 0 && std::regex_search(line, flag)) return true;
  return false;
}

bool has_fast_bfloat16(const c10::Device& device) {
  if (device.is_cuda()) return at::detail::getCUDAHooks().supportsBFloat16ConvolutionWithCuDNNv8();
  if (!device.is_cpu()) return false;
  std::ifstream in("/proc/cpuinfo");
  std::stringstream text;
  text << in.rdbuf();
  return cpuinfo_has_fast_bfloat16(text.str());
}

Precision usable_precision(Precision requested, const c10::Device& device) {
  if (requested == Precision::kFloat32 || has_fast_bfloat16(device)) return requested;
  spdlog::warn("precision: bfloat16 asked for, but {} has no fast bfloat16 matrix products ({}); using float32",
               device.str(),
               device.is_cuda() ? "compute capability below 8.0" : "no avx512_bf16 or amx_bf16 in /proc/cpuinfo");
  return Precision::kFloat32;
}

PrecisionScope::PrecisionScope(Precision precision, const c10::Device& device)
    : active_(precision == Precision::kBFloat16), cuda_(device.is_cuda()) {
  if (!active_) return;
  const c10::DeviceType type = cuda_ ? c10::kCUDA : c10::kCPU;
  was_enabled_ = compat::autocast_enabled(type);
  was_dtype_ = static_cast<int8_t>(compat::autocast_dtype(type));
  compat::set_autocast_dtype(type, at::kBFloat16);
  compat::set_autocast_enabled(type, true);
  at::autocast::increment_nesting();
}

PrecisionScope::~PrecisionScope() {
  if (!active_) return;
  if (at::autocast::decrement_nesting() == 0) at::autocast::clear_cache();
  const c10::DeviceType type = cuda_ ? c10::kCUDA : c10::kCPU;
  compat::set_autocast_enabled(type, was_enabled_);
  compat::set_autocast_dtype(type, static_cast<at::ScalarType>(was_dtype_));
}

Float32Scope::Float32Scope()
    : cpu_was_enabled_(compat::autocast_enabled(c10::kCPU)), cuda_was_enabled_(compat::autocast_enabled(c10::kCUDA)) {
  compat::set_autocast_enabled(c10::kCPU, false);
  compat::set_autocast_enabled(c10::kCUDA, false);
}

Float32Scope::~Float32Scope() {
  compat::set_autocast_enabled(c10::kCPU, cpu_was_enabled_);
  compat::set_autocast_enabled(c10::kCUDA, cuda_was_enabled_);
}

}  // namespace ms::model
