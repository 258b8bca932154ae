// The one place that decides whether the hand-written CPU kernels run (config `kernels`):
// it installs the kernel backend (cpu_backend.h) as the process's model::Backend, or the
// reference one. The kernels used outside the models' passes (the fused AdamW update of
// train/fused_adamw.h) ask kernels_enabled(). Process-wide: set it before models are
// prepared for inference or trained. A build configured with -DMS_KERNELS=OFF has no
// kernels: `auto` is then the reference path, and this header all that is left of them.
#pragma once
#include <cstdint>
#include <string>
#include <utility>
#include <vector>

#include "src/kernels/kernel_options.h"

namespace ms::kernels {

// The kernel backend's hooks (model/nn/backend.h) by the names `bench stream
// --kernels-off` takes, to measure what each pays: prepared products (oneDNN and the
// few-row products), whole blocks, the attention core, the one-pass layer norm, kernel
// teams for spans, decoding's draws, dropout's mask. Blocks need products.
enum class KernelHook { kProducts, kBlocks, kAttention, kLayerNorm, kSpans, kDecoding, kDropout };
inline const std::vector<std::pair<std::string, KernelHook>> kKernelHooks = {
    {"products", KernelHook::kProducts}, {"blocks", KernelHook::kBlocks},   {"attention", KernelHook::kAttention},
    {"layer_norm", KernelHook::kLayerNorm}, {"spans", KernelHook::kSpans}, {"decoding", KernelHook::kDecoding},
    {"dropout", KernelHook::kDropout}};

// Applies the choice, with `left_to_reference` hooks declined by the kernel backend (for
// models prepared afterwards); kCpu on a CPU without AVX-512 BF16, or in a build without
// the kernels, is a UsageError saying so.
void use_kernels(Kernels choice, const std::vector<KernelHook>& left_to_reference = {});
Kernels kernels_in_use();
// Whether the kernels may run: false under Kernels::kReference and in a build without them.
bool kernels_enabled();

// What this build's kernels can run on this CPU under the current choice, for the facts a
// benchmark reports.
struct KernelSupport {
  bool built = false;            // configured with MS_KERNELS=ON (the default)
  bool onednn_products = false;  // oneDNN-packed products (kernels/onednn_kernels.h)
  bool few_row_kernels = false;  // AVX-512 BF16 few-row kernels (kernels/few_row_matmul.h), on oneDNN-packed weights
};
KernelSupport kernel_support();

// What the kernels have done so far, for `bench stream` to split its time by: the seconds
// the calling thread has spent inside the product and attention kernels, and the kernel
// teams' counts (kernels/kernel_team.h). Zeros in a build without them.
struct KernelActivity {
  double seconds_on_this_thread = 0;
  int64_t kernels_split = 0;      // by the teams closed so far
  int64_t chunks_taken_over = 0;  // run by a caller for a thread that had not claimed them in time
};
KernelActivity kernel_activity();

}  // namespace ms::kernels
