// The one place that decides whether the hand-written CPU kernels run (config `kernels`):
// it installs the kernel backend (cpu_backend.h) as the process's model::Backend, or the
// reference one. The kernels used outside the models' passes (the fused AdamW update of
// train/fused_adamw.h) ask kernels_enabled(). Process-wide: set it before models are
// prepared for inference or trained.
#pragma once
#include "src/kernels/kernel_options.h"

namespace ms::kernels {

// Applies the choice; kCpu on a CPU without AVX-512 BF16 is a UsageError saying so.
void use_kernels(Kernels choice);
Kernels kernels_in_use();
// False under Kernels::kReference.
bool kernels_enabled();

}  // namespace ms::kernels
