// Copies between the motion code's Eigen matrices (row-major float) and tensors.
#pragma once
#include <torch/torch.h>

#include <cstring>

#include "src/motion/skeleton.h"

namespace ms {

inline torch::Tensor to_tensor(const motion::FeatureMatrix& features) {
  return torch::from_blob(const_cast<float*>(features.data()), {features.rows(), features.cols()}, torch::kFloat32)
      .clone();
}

// (T, D) tensor on any device -> a row-major float matrix.
inline motion::FeatureMatrix to_feature_matrix(const torch::Tensor& tensor) {
  const torch::Tensor cpu = tensor.to(torch::kCPU, torch::kFloat32).contiguous();
  motion::FeatureMatrix m(cpu.size(0), cpu.size(1));
  std::memcpy(m.data(), cpu.data_ptr<float>(), sizeof(float) * static_cast<size_t>(cpu.numel()));
  return m;
}

}  // namespace ms
