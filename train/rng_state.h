// Snapshots of LibTorch's default generators (CPU, and the CUDA one of the training
// device): dropout, masking and noise draw from them, so a resumed run restores them and
// validation runs between a capture and a restore.
#pragma once
#include <torch/torch.h>

#include <optional>

namespace ms::train {

struct RngState {
  torch::Tensor cpu;
  std::optional<torch::Tensor> cuda;  // present when captured for a CUDA device
};

RngState capture_rng(const c10::Device& device);
void restore_rng(const RngState& state, const c10::Device& device);

void save_rng(torch::serialize::OutputArchive& archive, const RngState& state);
RngState load_rng(torch::serialize::InputArchive& archive);

}  // namespace ms::train
