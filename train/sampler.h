// Deterministic, resumable data order: every epoch is a fresh permutation of the N items
// derived from (seed, epoch) alone, so the whole state is (epoch, position) and resuming
// replays exactly the order an uninterrupted run would have seen. The stream is the same
// for every world size: each rank draws the whole global batch and the trainer gives it
// its slice, so a run resumed with another number of ranks continues the same order.
#pragma once
#include <torch/torch.h>

#include <cstdint>
#include <vector>

namespace ms::train {

// splitmix64: decorrelates seeds derived from one another (seed, epoch, step, ...).
uint64_t split_mix(uint64_t x);

struct SamplerState {
  int64_t epoch = 0;
  int64_t position = 0;  // items of `epoch`'s permutation already drawn
};

class EpochSampler {
 public:
  EpochSampler(int64_t num_items, uint64_t seed);

  // The next `batch_size` items. Batches run on across epoch ends, so every batch is full
  // even when batch_size exceeds the data.
  std::vector<int64_t> next_batch(int64_t batch_size);

  // The permutation of all N items for `epoch`.
  std::vector<int64_t> permutation(int64_t epoch) const;
  int64_t items_per_epoch() const { return num_items_; }

  const SamplerState& state() const { return state_; }
  void restore(const SamplerState& state);

  // Checkpoint form. load() refuses (DataError) a state saved for another item count:
  // the order it describes no longer exists.
  void save(torch::serialize::OutputArchive& archive) const;
  void load(torch::serialize::InputArchive& archive);

 private:
  int64_t num_items_;
  uint64_t seed_;
  SamplerState state_;
  std::vector<int64_t> current_order_;  // permutation(state_.epoch), cached
};

}  // namespace ms::train
