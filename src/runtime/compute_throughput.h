// The matrix-product throughput the benchmarks divide floating-point work by to get a
// compute bound (bench train, bench stream, bench eval).
#pragma once
#include <c10/core/Device.h>

#include <cstdint>

#include "src/model/precision_options.h"

namespace ms::runtime {

// Sustained GFLOP/s of matrix products (rows × width) · (width × ffn) on `device`, in
// `precision`'s type (bfloat16 products for bfloat16 autocast), on the threads set now.
double matmul_gflops(int64_t rows, int64_t width, int64_t ffn, model::Precision precision, const c10::Device& device);

}  // namespace ms::runtime
