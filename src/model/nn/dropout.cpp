#include "src/model/nn/dropout.h"

#include "src/model/nn/backend.h"

namespace ms::model {

torch::Tensor dropout(const torch::Tensor& x, double p, bool training) {
  TORCH_CHECK(p >= 0 && p <= 1, "dropout probability must be in [0, 1], got ", p);
  if (!training || p == 0) return x;
  if (p == 1) return x * 0;
  if (torch::Tensor y = backend().dropout(x, p); y.defined()) return y;
  return torch::dropout(x, p, training);
}

}  // namespace ms::model
