// The few places where LibTorch's C++ API differs between the versions the project builds
// with (Debian 12's 1.13, Debian 13's 2.6, the official 2.x builds). Each shim tests the
// feature itself (a member's presence, a key's type, or CMake's compile test of a free
// function), never a version number, so a release that changes one of them again is
// caught at compile time here and nowhere else.
#pragma once
#include <ATen/autocast_mode.h>
#include <torch/optim/optimizer.h>
#ifdef MS_TORCH_SDPA
#include <ATen/ATen.h>
#endif

#include <sstream>
#include <string>
#include <type_traits>
#include <utility>

namespace ms::compat {

// The key of an optimizer's per-parameter state: the parameter's TensorImpl address as a
// string up to PyTorch 2.1, the address itself (void*) from 2.2 on. Optimizers of either
// kind key their state as torch::optim's own do, so archives hold the same moments.
using OptimizerStateKey =
    typename std::decay_t<decltype(std::declval<torch::optim::Optimizer&>().state())>::key_type;

template <typename Key = OptimizerStateKey>
Key optimizer_state_key(const at::Tensor& parameter) {
  if constexpr (std::is_same_v<Key, std::string>) {
    std::ostringstream text;  // c10::guts::to_string of the pointer, as 1.13's optimizers write it
    text << parameter.unsafeGetTensorImpl();
    return text.str();
  } else {
    return static_cast<Key>(parameter.unsafeGetTensorImpl());
  }
}

namespace detail {
template <typename Options>
auto request_libuv(Options& options, bool wanted, int) -> decltype(options.useLibUV = wanted, true) {
  options.useLibUV = wanted;
  return true;
}
template <typename Options>
bool request_libuv(Options&, bool, long) {
  return false;
}
}  // namespace detail

// c10d's TCPStore gained a libuv server (TCPStoreOptions::useLibUV, on by default) in 2.2;
// builds without libuv (Debian's) refuse that default. Sets the choice where the option
// exists; false where it does not (the only server such a build has).
template <typename TcpStoreOptions>
bool request_libuv(TcpStoreOptions& options, bool wanted) {
  return detail::request_libuv(options, wanted, 0);
}

// Autocast's state per device type: at::autocast::is_autocast_enabled(device) and its
// siblings in LibTorch 2.x (2.6 has them), whose per-device predecessors (is_cpu_enabled,
// ...) there print a deprecation warning on every call. A free function's presence cannot be tested
// in the language, so CMake's compile test sets MS_TORCH_AUTOCAST_BY_DEVICE.
inline bool autocast_enabled(c10::DeviceType device) {
#ifdef MS_TORCH_AUTOCAST_BY_DEVICE
  return at::autocast::is_autocast_enabled(device);
#else
  return device == c10::kCUDA ? at::autocast::is_enabled() : at::autocast::is_cpu_enabled();
#endif
}

inline void set_autocast_enabled(c10::DeviceType device, bool enabled) {
#ifdef MS_TORCH_AUTOCAST_BY_DEVICE
  at::autocast::set_autocast_enabled(device, enabled);
#else
  device == c10::kCUDA ? at::autocast::set_enabled(enabled) : at::autocast::set_cpu_enabled(enabled);
#endif
}

inline at::ScalarType autocast_dtype(c10::DeviceType device) {
#ifdef MS_TORCH_AUTOCAST_BY_DEVICE
  return at::autocast::get_autocast_dtype(device);
#else
  return device == c10::kCUDA ? at::autocast::get_autocast_gpu_dtype() : at::autocast::get_autocast_cpu_dtype();
#endif
}

inline void set_autocast_dtype(c10::DeviceType device, at::ScalarType dtype) {
#ifdef MS_TORCH_AUTOCAST_BY_DEVICE
  at::autocast::set_autocast_dtype(device, dtype);
#else
  device == c10::kCUDA ? at::autocast::set_autocast_gpu_dtype(dtype) : at::autocast::set_autocast_cpu_dtype(dtype);
#endif
}

// LibTorch's fused attention, at::scaled_dot_product_attention with an explicit scale (2.1
// on; CMake's compile test sets MS_TORCH_SDPA): softmax(q·kᵀ·scale + bias)·v with
// `dropout` on the weights, for q (B, heads, T, d) and k, v (B, heads, S, d). Its kernels
// keep the softmax in float32 for bfloat16 and half inputs. An undefined tensor where this
// LibTorch has none: the caller then runs the products itself.
inline at::Tensor fused_attention(const at::Tensor& q, const at::Tensor& k, const at::Tensor& v, const at::Tensor& bias,
                                  double dropout, double scale) {
#ifdef MS_TORCH_SDPA
  c10::optional<at::Tensor> mask;
  if (bias.defined()) mask = bias.to(q.scalar_type());  // its mask must be of the queries' type
  return at::scaled_dot_product_attention(q, k, v, mask, dropout, /*is_causal=*/false, scale);
#else
  (void)q, (void)k, (void)v, (void)bias, (void)dropout, (void)scale;
  return {};
#endif
}

}  // namespace ms::compat
