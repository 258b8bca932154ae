// How the ranks of a data-parallel run agree. The trainer sums gradients (with the step's
// loss weight and stop flag) through this interface in one place per step; a stage whose
// buffers derive from batch statistics (EMA codebooks) reduces those statistics and takes
// rank 0's random choices through the same object in Stage::finish_step. The c10d (Gloo, NCCL)
// implementation is in train/distributed.h; every rank makes the same calls in the same
// order with tensors of the same shapes.
#pragma once
#include <torch/torch.h>

#include <cstdint>
#include <memory>
#include <vector>

namespace ms::train {

class Collective {
 public:
  virtual ~Collective() = default;
  virtual int64_t rank() const = 0;
  virtual int64_t world_size() const = 0;
  // Replaces every tensor by its sum over the ranks, in place.
  virtual void all_reduce_sum(std::vector<torch::Tensor>& tensors) = 0;
  // Replaces every tensor by rank 0's, in place.
  virtual void broadcast_from_first(std::vector<torch::Tensor>& tensors) = 0;
  // Bytes this rank has handed to collectives so far (0 for one rank).
  virtual int64_t bytes_communicated() const = 0;

  // Replaces every tensor by its mean over the ranks, in place.
  void all_reduce_mean(std::vector<torch::Tensor>& tensors) {
    all_reduce_sum(tensors);
    if (world_size() > 1)
      for (auto& t : tensors) t.div_(static_cast<double>(world_size()));
  }
  // Only rank 0 logs and writes files.
  bool is_main() const { return rank() == 0; }
};

// World of one: sums and broadcasts over one rank leave the tensors as they are.
class SingleProcess final : public Collective {
 public:
  int64_t rank() const override { return 0; }
  int64_t world_size() const override { return 1; }
  void all_reduce_sum(std::vector<torch::Tensor>&) override {}
  void broadcast_from_first(std::vector<torch::Tensor>&) override {}
  int64_t bytes_communicated() const override { return 0; }
};

inline std::shared_ptr<Collective> single_process() { return std::make_shared<SingleProcess>(); }

}  // namespace ms::train
