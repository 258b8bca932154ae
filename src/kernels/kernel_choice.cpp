#include "src/kernels/kernel_choice.h"

#include <atomic>

#include "src/kernels/kernels_built.h"  // generated: MS_HAVE_KERNELS
#include "src/model/nn/backend.h"
#include "src/util/error.h"

#if MS_HAVE_KERNELS
#include "src/kernels/cpu_backend.h"
#include "src/kernels/few_row_matmul.h"
#include "src/kernels/kernel_team.h"
#include "src/kernels/onednn_kernels.h"
#endif

namespace ms::kernels {
namespace {
std::atomic<Kernels> chosen{Kernels::kReference};
}  // namespace

void use_kernels(Kernels choice, [[maybe_unused]] const std::vector<KernelHook>& left_to_reference) {
#if MS_HAVE_KERNELS
  if (choice == Kernels::kCpu && !FewRowMatmul::cpu_has_instructions())
    throw UsageError("kernels: cpu: this CPU has no AVX-512 BF16, which the few-row kernels need; use auto or reference");
  // The few-row kernels run on weights packed through oneDNN's, which this build may lack.
  if (choice == Kernels::kCpu && !PackedMatmul::available())
    throw UsageError("kernels: cpu: this build packs no weights (its kernels are written for the system oneDNN 2 "
                     "beside the system LibTorch: docs/install.md); use auto or reference");
  chosen = choice;
  leave_to_reference(left_to_reference);
  model::use_backend(choice == Kernels::kReference ? model::reference_backend() : cpu_backend());
#else
  if (choice == Kernels::kCpu)
    throw UsageError("kernels: cpu: this build has no CPU kernels (configured with -DMS_KERNELS=OFF); use auto or reference");
  chosen = choice;
#endif
}

Kernels kernels_in_use() { return chosen; }

bool kernels_enabled() { return MS_HAVE_KERNELS && chosen != Kernels::kReference; }

KernelSupport kernel_support() {
#if MS_HAVE_KERNELS
  // The few-row kernels read weights packed by PackedMatmul: without oneDNN none run.
  return {true, PackedMatmul::available(), PackedMatmul::available() && FewRowMatmul::supported()};
#else
  return {};
#endif
}

KernelActivity kernel_activity() {
#if MS_HAVE_KERNELS
  const KernelTeamCounts team = kernel_team_counts();
  return {kernel_seconds_on_this_thread(), team.kernels_split, team.chunks_taken_over};
#else
  return {};
#endif
}

}  // namespace ms::kernels
