// Reading one per-clip feature file (<id>.npy, T x 263, float32 or float64) with
// every check a dataset loader needs, shared by the HumanML3D and BABEL readers.
#pragma once
#include <filesystem>
#include <optional>

#include "src/data/problem.h"
#include "src/motion/skeleton.h"

namespace ms::data {

// Fewer frames than this cannot be a motion (HumanML3D features of T frames come
// from T+1 joint frames; a single frame has no velocity). Shorter-than-training
// clips are not problems: training_items filters them like the official loader.
constexpr int kMinClipFrames = 2;

// The features, or nullopt with the reasons appended to `problems`: missing or
// unreadable file, not a 2-D array of width 263, fewer than kMinClipFrames frames,
// NaN/Inf values (reported once with the first bad frame and dimension). float64
// values beyond float range become Inf and are reported the same way.
std::optional<motion::FeatureMatrix> read_feature_file(const std::filesystem::path& path,
                                                       DataProblems& problems);

// A per-dimension statistics vector ((263,) float32/float64: Mean.npy, Std.npy,
// t2m_mean.npy, ...), or nullopt with the reason appended: missing, unreadable,
// another shape, non-finite values, or (must_be_positive) a value <= 0.
std::optional<Eigen::VectorXf> read_statistic_file(const std::filesystem::path& path, bool must_be_positive,
                                                   DataProblems& problems);

// The first non-finite entry as "frame F, dimension D", or empty when all are finite.
std::string first_non_finite(const float* values, size_t count, int width);

}  // namespace ms::data
