// The one place that decides whether the hand-written CPU kernels run: the few-row
// products, attention and blocks, the kernel team, the one-pass layer norm, oneDNN's packed
// products and attention core, the fused guided draw, top-k and re-masking of decoding,
// dropout's mask and the fused AdamW update. Each asks kernels_enabled() beside its own
// conditions (device, precision, shapes) and otherwise takes LibTorch's operators.
// Process-wide: set it before models are built, packed for inference or trained.
#pragma once
#include "src/model/kernel_options.h"

namespace ms::model {

// Applies the choice; kCpu on a CPU without AVX-512 BF16 is a UsageError saying so.
void use_kernels(Kernels choice);
Kernels kernels_in_use();
// False under Kernels::kReference.
bool kernels_enabled();

}  // namespace ms::model
