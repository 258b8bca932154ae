// How ranks of a data-parallel run agree. The trainer averages gradients through this
// interface in exactly one place (after backward, before clipping); a stage whose buffers
// are updated from batch statistics (EMA codebooks) reduces those statistics through the
// same object, which it receives in every Batch. Only the single-process case exists
// now; a c10d (Gloo/NCCL) implementation slots in behind the same three calls.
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
  // Replaces every tensor by its mean over the ranks, in place.
  virtual void all_reduce_mean(std::vector<torch::Tensor>& tensors) = 0;
  // Only rank 0 logs and writes files.
  bool is_main() const { return rank() == 0; }
};

// World of one: the mean over one rank is the tensor itself.
class SingleProcess final : public Collective {
 public:
  int64_t rank() const override { return 0; }
  int64_t world_size() const override { return 1; }
  void all_reduce_mean(std::vector<torch::Tensor>&) override {}
};

inline std::shared_ptr<Collective> single_process() { return std::make_shared<SingleProcess>(); }

}  // namespace ms::train
