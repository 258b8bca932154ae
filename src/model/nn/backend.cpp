#include "src/model/nn/backend.h"

#include <atomic>

namespace ms::model {
namespace {

class ReferenceBackend final : public Backend {
 public:
  const char* name() const override { return "reference"; }
};

std::atomic<const Backend*> in_use{&reference_backend()};

}  // namespace

const Backend& reference_backend() {
  static const ReferenceBackend reference;
  return reference;
}

const Backend& backend() { return *in_use.load(std::memory_order_acquire); }

void use_backend(const Backend& chosen) { in_use.store(&chosen, std::memory_order_release); }

}  // namespace ms::model
