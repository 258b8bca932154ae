// Dataset feature statistics, computed the way HumanML3D computes Mean.npy/Std.npy.
#pragma once
#include <Eigen/Core>
#include <vector>

#include "src/motion/skeleton.h"

namespace ms::data {

struct FeatureStatistics {
  Eigen::VectorXf mean;  // kFeatureDim
  Eigen::VectorXf std;   // kFeatureDim
};

// Per-dimension mean over all frames of all clips; per-dimension std averaged within
// each of the 7 feature groups (root angular velocity, root XZ velocity, root height,
// positions, rotations, velocities, foot contacts), as HumanML3D's Std.npy.
FeatureStatistics compute_statistics(const std::vector<const motion::FeatureMatrix*>& clips);

}  // namespace ms::data
