// Which hand-written CPU kernels the models may run on (config `kernels`;
// kernels/kernel_choice.h applies it).
#pragma once
#include <string>
#include <utility>
#include <vector>

namespace ms::kernels {

// auto: each kernel where this build and this CPU support it. reference: none of them,
// LibTorch's operators only: the plain path, on every device and LibTorch, that the
// parity tests compare the kernels against. cpu: as auto, and an error where the few-row
// kernels cannot run (a CPU without AVX-512 BF16, a build without oneDNN 2's packed
// weights), for runs that must not silently fall back.
enum class Kernels { kAuto, kReference, kCpu };
// The names configs use.
inline const std::vector<std::pair<std::string, Kernels>> kKernelChoices = {
    {"auto", Kernels::kAuto}, {"reference", Kernels::kReference}, {"cpu", Kernels::kCpu}};

}  // namespace ms::kernels
