// Deterministic randomness for the synthetic data. std::uniform_real_distribution and
// friends are not specified bit-for-bit (libstdc++ and libc++ differ), so every draw
// here is computed from the raw std::mt19937_64 stream, whose output the standard
// does fix: a seed gives the same dataset on every platform.
#pragma once
#include <cstdint>
#include <random>
#include <vector>

namespace ms::synth {

class Random {
 public:
  explicit Random(uint64_t seed) : engine_(seed) {}

  uint64_t bits() { return engine_(); }
  // Uniform in [0, 1), 53 random bits.
  double uniform() { return static_cast<double>(engine_() >> 11) * 0x1.0p-53; }
  double uniform(double low, double high) { return low + (high - low) * uniform(); }
  // Uniform integer in [low, high], both inclusive.
  int integer(int low, int high) {
    const int span = high - low + 1;
    const int offset = static_cast<int>(uniform() * span);
    return low + (offset < span ? offset : span - 1);
  }
  bool chance(double probability) { return uniform() < probability; }
  double sign() { return chance(0.5) ? 1.0 : -1.0; }
  template <typename T>
  const T& pick(const std::vector<T>& items) {
    return items[static_cast<size_t>(integer(0, static_cast<int>(items.size()) - 1))];
  }

 private:
  std::mt19937_64 engine_;
};

// An independent seed for item `index` of stream `stream` (splitmix64 finaliser), so
// each clip depends only on (seed, its index) and not on how many clips came before.
inline uint64_t derive_seed(uint64_t seed, uint64_t stream, uint64_t index) {
  uint64_t z = seed ^ (stream * 0x9E3779B97F4A7C15ull) ^ (index * 0xD1B54A32D192ED03ull);
  z += 0x9E3779B97F4A7C15ull;
  z = (z ^ (z >> 30)) * 0xBF58476D1CE4E5B9ull;
  z = (z ^ (z >> 27)) * 0x94D049BB133111EBull;
  return z ^ (z >> 31);
}

}  // namespace ms::synth
