#include "train/sampler.h"

#include <random>
#include <string>
#include <utility>

#include "src/util/error.h"

namespace ms::train {

namespace {

// splitmix64: decorrelates the (seed, epoch) pair before it seeds the engine.
uint64_t mix(uint64_t x) {
  x += 0x9E3779B97F4A7C15ull;
  x = (x ^ (x >> 30)) * 0xBF58476D1CE4E5B9ull;
  x = (x ^ (x >> 27)) * 0x94D049BB133111EBull;
  return x ^ (x >> 31);
}

// Uniform integer in [0, bound) by rejection. std::uniform_int_distribution and
// std::shuffle differ between standard libraries; mt19937_64's output does not, so this
// keeps the data order identical across platforms.
uint64_t uniform_below(std::mt19937_64& engine, uint64_t bound) {
  const uint64_t limit = UINT64_MAX - UINT64_MAX % bound;
  uint64_t draw;
  do draw = engine(); while (draw >= limit);
  return draw % bound;
}

int64_t read_int(torch::serialize::InputArchive& archive, const std::string& key) {
  c10::IValue value;
  archive.read(key, value);
  return value.toInt();
}

}  // namespace

EpochSampler::EpochSampler(int64_t num_items, uint64_t seed, int64_t rank, int64_t world_size)
    : num_items_(num_items), seed_(seed), rank_(rank), world_size_(world_size) {
  if (world_size < 1 || rank < 0 || rank >= world_size)
    throw UsageError("sampler: rank " + std::to_string(rank) + " is outside world size " +
                     std::to_string(world_size));
  if (num_items < world_size)
    throw DataError("sampler: " + std::to_string(num_items) + " training items cannot feed " +
                    std::to_string(world_size) + " rank(s)");
  current_shard_ = shard(0);
}

std::vector<int64_t> EpochSampler::permutation(int64_t epoch) const {
  std::vector<int64_t> order(static_cast<size_t>(num_items_));
  for (int64_t i = 0; i < num_items_; ++i) order[static_cast<size_t>(i)] = i;
  std::mt19937_64 engine(mix(seed_ ^ mix(static_cast<uint64_t>(epoch))));
  for (size_t i = order.size() - 1; i > 0; --i) std::swap(order[i], order[uniform_below(engine, i + 1)]);
  return order;
}

std::vector<int64_t> EpochSampler::shard(int64_t epoch) const {
  const std::vector<int64_t> order = permutation(epoch);
  std::vector<int64_t> mine;
  mine.reserve(static_cast<size_t>(items_per_epoch()));
  for (int64_t i = 0; i < items_per_epoch(); ++i)
    mine.push_back(order[static_cast<size_t>(i * world_size_ + rank_)]);
  return mine;
}

std::vector<int64_t> EpochSampler::next_batch(int64_t batch_size) {
  std::vector<int64_t> batch;
  batch.reserve(static_cast<size_t>(batch_size));
  while (static_cast<int64_t>(batch.size()) < batch_size) {
    if (state_.position == items_per_epoch()) restore({state_.epoch + 1, 0});
    batch.push_back(current_shard_[static_cast<size_t>(state_.position++)]);
  }
  return batch;
}

void EpochSampler::restore(const SamplerState& state) {
  if (state.epoch < 0 || state.position < 0 || state.position > items_per_epoch())
    throw DataError("sampler: state (epoch " + std::to_string(state.epoch) + ", position " +
                    std::to_string(state.position) + ") is outside an epoch of " +
                    std::to_string(items_per_epoch()) + " items");
  if (state.epoch != state_.epoch || current_shard_.empty()) current_shard_ = shard(state.epoch);
  state_ = state;
}

void EpochSampler::save(torch::serialize::OutputArchive& archive) const {
  archive.write("num_items", c10::IValue(num_items_));
  archive.write("world_size", c10::IValue(world_size_));
  archive.write("epoch", c10::IValue(state_.epoch));
  archive.write("position", c10::IValue(state_.position));
}

void EpochSampler::load(torch::serialize::InputArchive& archive) {
  const int64_t saved_items = read_int(archive, "num_items");
  const int64_t saved_world = read_int(archive, "world_size");
  if (saved_items != num_items_)
    throw DataError("sampler: the checkpoint shuffled " + std::to_string(saved_items) +
                    " training items, the dataset now has " + std::to_string(num_items_));
  if (saved_world != world_size_)
    throw DataError("sampler: the checkpoint was written with world size " + std::to_string(saved_world) +
                    ", this run has " + std::to_string(world_size_));
  restore({read_int(archive, "epoch"), read_int(archive, "position")});
}

}  // namespace ms::train
