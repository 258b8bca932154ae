#include "src/data/normalization.h"

#include "src/data/feature_file.h"
#include "src/data/statistics.h"
#include "src/motion/features.h"
#include "src/util/error.h"

namespace ms::data {

Normalizer::Normalizer(Eigen::VectorXf mean, Eigen::VectorXf std) : mean_(std::move(mean)), std_(std::move(std)) {
  if (mean_.size() != motion::kFeatureDim || std_.size() != motion::kFeatureDim)
    throw DataError("normalisation statistics must have " + std::to_string(motion::kFeatureDim) +
                    " entries, got mean " + std::to_string(mean_.size()) + " and std " +
                    std::to_string(std_.size()));
  if (!mean_.allFinite() || !std_.allFinite() || (std_.array() <= 0.0f).any())
    throw DataError("normalisation statistics must be finite with std > 0");
}

Normalizer::Normalizer(const FeatureStatistics& statistics) : Normalizer(statistics.mean, statistics.std) {}

Normalizer Normalizer::with_feat_bias(double feat_bias) const {
  if (!(feat_bias > 0.0)) throw UsageError("feat_bias must be > 0, got " + std::to_string(feat_bias));
  namespace slice = motion::feature_slice;
  Eigen::VectorXf std = std_;
  const float bias = static_cast<float>(feat_bias);
  std.segment(0, slice::kPositions) /= bias;  // root angular velocity, XZ velocity, height
  std.segment(slice::kFootContacts, motion::kFeatureDim - slice::kFootContacts) /= bias;
  return Normalizer(mean_, std);
}

motion::FeatureMatrix Normalizer::normalize(const motion::FeatureMatrix& features) const {
  return ((features.rowwise() - mean_.transpose()).array().rowwise() / std_.transpose().array()).matrix();
}

motion::FeatureMatrix Normalizer::denormalize(const motion::FeatureMatrix& normalized) const {
  return ((normalized.array().rowwise() * std_.transpose().array()).rowwise() + mean_.transpose().array()).matrix();
}

Normalizer load_normalizer(const std::filesystem::path& mean_path, const std::filesystem::path& std_path) {
  DataProblems problems;
  auto mean = read_statistic_file(mean_path, false, problems);
  auto std = read_statistic_file(std_path, true, problems);
  if (!problems.empty()) throw DataError(problems.front().to_string());
  return Normalizer(std::move(*mean), std::move(*std));
}

}  // namespace ms::data
