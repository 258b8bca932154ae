#include "train/sampler.h"

#include <random>
#include <string>
#include <utility>

#include "src/util/error.h"

namespace ms::train {

uint64_t split_mix(uint64_t x) {
  x += 0x9E3779B97F4A7C15ull;
  x = (x ^ (x >> 30)) * 0xBF58476D1CE4E5B9ull;
  x = (x ^ (x >> 27)) * 0x94D049BB133111EBull;
  return x ^ (x >> 31);
}

namespace {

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

EpochSampler::EpochSampler(int64_t num_items, uint64_t seed) : num_items_(num_items), seed_(seed) {
  if (num_items < 1) throw DataError("sampler: there are no training items");
  current_order_ = permutation(0);
}

std::vector<int64_t> EpochSampler::permutation(int64_t epoch) const {
  std::vector<int64_t> order(static_cast<size_t>(num_items_));
  for (int64_t i = 0; i < num_items_; ++i) order[static_cast<size_t>(i)] = i;
  std::mt19937_64 engine(split_mix(seed_ ^ split_mix(static_cast<uint64_t>(epoch))));
  for (size_t i = order.size() - 1; i > 0; --i) std::swap(order[i], order[uniform_below(engine, i + 1)]);
  return order;
}

std::vector<int64_t> EpochSampler::next_batch(int64_t batch_size) {
  std::vector<int64_t> batch;
  batch.reserve(static_cast<size_t>(batch_size));
  while (static_cast<int64_t>(batch.size()) < batch_size) {
    if (state_.position == items_per_epoch()) restore({state_.epoch + 1, 0});
    batch.push_back(current_order_[static_cast<size_t>(state_.position++)]);
  }
  return batch;
}

void EpochSampler::restore(const SamplerState& state) {
  if (state.epoch < 0 || state.position < 0 || state.position > items_per_epoch())
    throw DataError("sampler: state (epoch " + std::to_string(state.epoch) + ", position " +
                    std::to_string(state.position) + ") is outside an epoch of " +
                    std::to_string(items_per_epoch()) + " items");
  if (state.epoch != state_.epoch || current_order_.empty()) current_order_ = permutation(state.epoch);
  state_ = state;
}

void EpochSampler::save(torch::serialize::OutputArchive& archive) const {
  archive.write("num_items", c10::IValue(num_items_));
  archive.write("epoch", c10::IValue(state_.epoch));
  archive.write("position", c10::IValue(state_.position));
}

void EpochSampler::load(torch::serialize::InputArchive& archive) {
  const int64_t saved_items = read_int(archive, "num_items");
  if (saved_items != num_items_)
    throw DataError("sampler: the checkpoint shuffled " + std::to_string(saved_items) +
                    " training items, the dataset now has " + std::to_string(num_items_));
  restore({read_int(archive, "epoch"), read_int(archive, "position")});
}

}  // namespace ms::train
