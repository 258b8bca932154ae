#include "src/runtime/compute_throughput.h"

#include <torch/torch.h>

#include <chrono>

#include "src/model/inference_weights.h"
#include "src/model/nn/linear.h"
#include "src/model/nn/precision.h"

namespace ms::runtime {

double matmul_gflops(int64_t rows, int64_t width, int64_t ffn, model::Precision precision, const c10::Device& device,
                     Products products) {
  torch::InferenceMode inference;
  const auto type = precision == model::Precision::kBFloat16 ? torch::kBFloat16 : torch::kFloat32;
  const auto options = torch::TensorOptions().dtype(type).device(device);
  const torch::Tensor a = torch::randn({rows, width}, options), b = torch::randn({width, ffn}, options);
  model::Linear linear(torch::nn::LinearOptions(width, ffn).bias(false));
  linear->to(device);
  model::store_matmul_weights_for_inference(*linear, precision);
  const model::PrecisionScope scope(precision, device);
  const auto product = [&] { return products == Products::kInference ? linear(a) : torch::matmul(a, b); };
  // A tensor's values on the host wait for the device to finish the products before it.
  const auto finish = [](const torch::Tensor& t) { t.select(0, 0).select(0, 0).item<float>(); };
  finish(product());
  int64_t n = 0;
  const auto start = std::chrono::steady_clock::now();
  double seconds = 0;
  while (seconds < 0.5) {
    finish(product());
    ++n;
    seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
  }
  return 2.0 * static_cast<double>(rows * width * ffn * n) / seconds / 1e9;
}

}  // namespace ms::runtime
