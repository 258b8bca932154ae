// The matrix-product throughput the benchmarks divide floating-point work by to get a
// compute bound (bench train, bench stream, bench eval).
#pragma once
#include <c10/core/Device.h>

#include <cstdint>

#include "src/model/nn/precision_options.h"

namespace ms::runtime {

// Which kernel the products run on: LibTorch's, as training runs them, or a model::Linear
// prepared for inference (model/inference_weights.h: on the CPU in bfloat16, weights
// packed once), as generation and streaming run them.
enum class Products { kTraining, kInference };

// Sustained GFLOP/s of matrix products (rows × width) · (width × ffn) on `device`, in
// `precision`'s type (bfloat16 products for bfloat16 autocast), on the threads set now.
double matmul_gflops(int64_t rows, int64_t width, int64_t ffn, model::Precision precision, const c10::Device& device,
                     Products products);

}  // namespace ms::runtime
