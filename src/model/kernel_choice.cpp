#include "src/model/kernel_choice.h"

#include <atomic>

#include "src/model/few_row_matmul.h"
#include "src/util/error.h"

namespace ms::model {
namespace {
std::atomic<Kernels> chosen{Kernels::kAuto};
}  // namespace

void use_kernels(Kernels choice) {
  if (choice == Kernels::kCpu && !FewRowMatmul::cpu_has_instructions())
    throw UsageError("kernels: cpu: this CPU has no AVX-512 BF16, which the few-row kernels need; use auto or reference");
  chosen = choice;
}

Kernels kernels_in_use() { return chosen; }

bool kernels_enabled() { return chosen != Kernels::kReference; }

}  // namespace ms::model
