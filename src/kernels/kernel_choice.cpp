#include "src/kernels/kernel_choice.h"

#include <atomic>

#include "src/kernels/cpu_backend.h"
#include "src/kernels/few_row_matmul.h"
#include "src/model/nn/backend.h"
#include "src/util/error.h"

namespace ms::kernels {
namespace {
std::atomic<Kernels> chosen{Kernels::kReference};
}  // namespace

void use_kernels(Kernels choice) {
  if (choice == Kernels::kCpu && !FewRowMatmul::cpu_has_instructions())
    throw UsageError("kernels: cpu: this CPU has no AVX-512 BF16, which the few-row kernels need; use auto or reference");
  chosen = choice;
  model::use_backend(choice == Kernels::kReference ? model::reference_backend() : cpu_backend());
}

Kernels kernels_in_use() { return chosen; }

bool kernels_enabled() { return chosen != Kernels::kReference; }

}  // namespace ms::kernels
