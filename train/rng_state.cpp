#include "train/rng_state.h"

#include <ATen/Context.h>
#include <spdlog/spdlog.h>

#include <mutex>

namespace ms::train {

namespace {
at::Generator default_generator(const c10::Device& device) {
  return at::globalContext().defaultGenerator(device.is_cuda() && !device.has_index()
                                                  ? c10::Device(c10::kCUDA, 0) : device);
}

torch::Tensor state_of(at::Generator generator) {
  std::lock_guard<std::mutex> lock(generator.mutex());
  return generator.get_state();
}

void set_state_of(at::Generator generator, const torch::Tensor& state) {
  std::lock_guard<std::mutex> lock(generator.mutex());
  generator.set_state(state.to(torch::kCPU));  // generator states are CPU byte tensors
}
}  // namespace

RngState capture_rng(const c10::Device& device) {
  RngState state{state_of(default_generator(c10::Device(c10::kCPU))), std::nullopt};
  if (device.is_cuda()) state.cuda = state_of(default_generator(device));
  return state;
}

void restore_rng(const RngState& state, const c10::Device& device) {
  set_state_of(default_generator(c10::Device(c10::kCPU)), state.cpu);
  if (device.is_cuda()) {
    if (state.cuda)
      set_state_of(default_generator(device), *state.cuda);
    else
      spdlog::warn("checkpoint has no CUDA generator state: CUDA random draws will not replay exactly");
  }
}

void save_rng(torch::serialize::OutputArchive& archive, const RngState& state) {
  archive.write("cpu", state.cpu, /*is_buffer=*/true);
  if (state.cuda) archive.write("cuda", *state.cuda, /*is_buffer=*/true);
}

RngState load_rng(torch::serialize::InputArchive& archive) {
  RngState state;
  archive.read("cpu", state.cpu, /*is_buffer=*/true);
  torch::Tensor cuda;
  if (archive.try_read("cuda", cuda, /*is_buffer=*/true)) state.cuda = cuda;
  return state;
}

}  // namespace ms::train
