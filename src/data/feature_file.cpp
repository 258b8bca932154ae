#include "src/data/feature_file.h"

#include <cmath>
#include <cstdint>
#include <cstring>

#include "src/util/error.h"
#include "src/util/npy.h"

namespace ms::data {
namespace {

std::optional<Array<float>> read_array(const std::filesystem::path& path, DataProblems& problems) {
  std::error_code ec;
  if (!std::filesystem::is_regular_file(path, ec)) {
    problems.push_back({path, 0, "missing file"});
    return std::nullopt;
  }
  try {
    return read_npy<float>(path);
  } catch (const DataError& e) {
    problems.push_back(problem_from_error(path, e));
    return std::nullopt;
  }
}

// NaN and Inf are the floats whose exponent bits are all ones. An integer OR over
// the whole array, without an early exit, vectorises (a scalar isfinite() loop
// does not); this runs over every frame loaded.
bool all_finite(const float* values, size_t count) {
  constexpr uint32_t kExponent = 0x7f800000u;
  uint32_t non_finite = 0;
  for (size_t i = 0; i < count; ++i) {
    uint32_t bits;
    std::memcpy(&bits, values + i, sizeof bits);
    non_finite |= static_cast<uint32_t>((bits & kExponent) == kExponent);
  }
  return non_finite == 0;
}

}  // namespace


std::string first_non_finite(const float* values, size_t count, int width) {
  if (all_finite(values, count)) return {};
  for (size_t i = 0; i < count; ++i)
    if (!std::isfinite(values[i]))
      return "frame " + std::to_string(i / width) + ", dimension " + std::to_string(i % width);
  return {};
}

std::optional<motion::FeatureMatrix> read_feature_file(const std::filesystem::path& path,
                                                       DataProblems& problems) {
  auto array = read_array(path, problems);
  if (!array) return std::nullopt;
  if (array->shape.size() != 2 || array->shape[1] != motion::kFeatureDim) {
    problems.push_back({path, 0, "expected shape (T, " + std::to_string(motion::kFeatureDim) + "), found " +
                                     array->shape_string()});
    return std::nullopt;
  }
  const int64_t frames = array->shape[0];
  if (frames < kMinClipFrames) {
    problems.push_back({path, 0, "too short: " + std::to_string(frames) + " frame(s), need at least " +
                                     std::to_string(kMinClipFrames)});
    return std::nullopt;
  }
  if (auto where = first_non_finite(array->data.data(), array->data.size(), motion::kFeatureDim); !where.empty()) {
    problems.push_back({path, 0, "NaN or Inf value at " + where});
    return std::nullopt;
  }
  motion::FeatureMatrix features(frames, motion::kFeatureDim);
  std::copy(array->data.begin(), array->data.end(), features.data());
  return features;
}

std::optional<Eigen::VectorXf> read_statistic_file(const std::filesystem::path& path, bool must_be_positive,
                                                   DataProblems& problems) {
  auto array = read_array(path, problems);
  if (!array) return std::nullopt;
  if (array->shape != std::vector<int64_t>{motion::kFeatureDim}) {
    problems.push_back({path, 0, "expected shape (" + std::to_string(motion::kFeatureDim) + ",), found " +
                                     array->shape_string()});
    return std::nullopt;
  }
  for (int d = 0; d < motion::kFeatureDim; ++d) {
    const float v = array->data[d];
    if (!std::isfinite(v) || (must_be_positive && !(v > 0.0f))) {
      problems.push_back({path, 0, "dimension " + std::to_string(d) + " is " + std::to_string(v) +
                                       (must_be_positive ? ", must be finite and > 0" : ", must be finite")});
      return std::nullopt;
    }
  }
  return Eigen::Map<const Eigen::VectorXf>(array->data.data(), motion::kFeatureDim);
}

}  // namespace ms::data
