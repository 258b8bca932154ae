// A layer norm for matrix products to read, in one pass: rows normalised in float32 and
// written as bfloat16, the values the bfloat16 products would have rounded LibTorch's
// layer norm to, without its layer norm and cast. On a CPU with AVX-512 BF16, for passes
// that record no gradient; the kernel backend's normalise_for_products
// (kernels/cpu_backend.h).
#pragma once
#include <torch/torch.h>

#include <cstdint>

#include "src/model/nn/layer_norm.h"

namespace ms::kernels {

// Whether normalise_in_one_pass takes `input`.
bool normalises_in_one_pass(const model::LayerNormImpl& norm, const torch::Tensor& input);
// `input` normalised by `norm` as bfloat16, or undefined where it does not take it.
torch::Tensor normalise_in_one_pass(const model::LayerNormImpl& norm, const torch::Tensor& input);
// The one pass on `rows` float32 rows of the norm's width at `x`, written to `out` as
// bfloat16 bits, for a pass that keeps its rows in its own buffers (kernels/few_row_block.h).
// Needs normalises_in_one_pass() of a float32 input.
void normalise_rows(const model::LayerNormImpl& norm, const float* x, int64_t rows, uint16_t* out);

}  // namespace ms::kernels
