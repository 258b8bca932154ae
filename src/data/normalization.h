// Feature normalisation (x - mean) / std, with HumanML3D's feat_bias weighting.
#pragma once
#include <filesystem>

#include "src/motion/skeleton.h"

namespace ms::data {

struct FeatureStatistics;

class Normalizer {
 public:
  // mean and std of kFeatureDim entries each, std > 0 (DataError otherwise).
  Normalizer(Eigen::VectorXf mean, Eigen::VectorXf std);
  explicit Normalizer(const FeatureStatistics& statistics);

  // The T2M evaluator's weighting: std divided by feat_bias on the root dims 0..3
  // and the 4 foot-contact dims 259..262, so those few dims weigh feat_bias times
  // more after normalisation (text-to-motion's Text2MotionDataset). The T2M evaluator's
  // distributed statistics (Comp_v6_KLD01/meta/std.npy, MDM's dataset/t2m_std.npy) are
  // Std.npy so divided by 25, as tests/normalization_test.cpp checks.
  Normalizer with_feat_bias(double feat_bias) const;

  motion::FeatureMatrix normalize(const motion::FeatureMatrix& features) const;
  motion::FeatureMatrix denormalize(const motion::FeatureMatrix& normalized) const;

  const Eigen::VectorXf& mean() const { return mean_; }
  const Eigen::VectorXf& std() const { return std_; }

 private:
  Eigen::VectorXf mean_;
  Eigen::VectorXf std_;
};

// A Normalizer from a mean/std .npy pair ((263,), float32 or float64) such as the
// evaluator statistics t2m_mean.npy / t2m_std.npy; DataError naming the file when one
// is missing, has another length, is not finite or has a std <= 0.
Normalizer load_normalizer(const std::filesystem::path& mean_path, const std::filesystem::path& std_path);

}  // namespace ms::data
