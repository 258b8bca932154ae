// Deterministic, resumable data order: every epoch is a fresh permutation of the N items
// derived from (seed, epoch) alone, so the whole state is (epoch, position) and resuming
// replays exactly the order an uninterrupted run would have seen. For data parallelism
// rank r of W takes permutation entries r, r+W, r+2W, ... (disjoint shards); the last
// N mod W entries of each epoch's permutation are skipped so every rank sees the same
// number of items per epoch.
#pragma once
#include <torch/torch.h>

#include <cstdint>
#include <vector>

namespace ms::train {

struct SamplerState {
  int64_t epoch = 0;
  int64_t position = 0;  // items of this rank's shard already drawn in `epoch`
};

class EpochSampler {
 public:
  EpochSampler(int64_t num_items, uint64_t seed, int64_t rank = 0, int64_t world_size = 1);

  // The next `batch_size` items of this rank's stream. Batches run on across epoch ends,
  // so every batch is full even when batch_size exceeds the shard.
  std::vector<int64_t> next_batch(int64_t batch_size);

  // The permutation of all N items for `epoch` (the same on every rank).
  std::vector<int64_t> permutation(int64_t epoch) const;
  // This rank's items of `epoch`, in the order they are drawn.
  std::vector<int64_t> shard(int64_t epoch) const;
  int64_t items_per_epoch() const { return num_items_ / world_size_; }

  const SamplerState& state() const { return state_; }
  void restore(const SamplerState& state);

  // Checkpoint form. load() refuses (DataError) a state saved for another item count or
  // world size: the order it describes no longer exists.
  void save(torch::serialize::OutputArchive& archive) const;
  void load(torch::serialize::InputArchive& archive);

 private:
  int64_t num_items_;
  uint64_t seed_;
  int64_t rank_;
  int64_t world_size_;
  SamplerState state_;
  std::vector<int64_t> current_shard_;  // shard(state_.epoch), cached
};

}  // namespace ms::train
