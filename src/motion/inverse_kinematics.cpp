// HumanML3D's Skeleton.inverse_kinematics_np (common/skeleton.py).
#include "src/motion/facing.h"
#include "src/motion/gaussian_filter.h"
#include "src/motion/quaternion.h"
#include "src/motion/skeleton.h"

namespace ms::motion {

namespace {
constexpr double kFacingSmoothingSigma = 20.0;  // frames
}

std::vector<PoseRotations> inverse_kinematics(const std::vector<JointPositions>& joints,
                                              bool smooth_forward) {
  const size_t frames = joints.size();
  std::vector<Eigen::Vector3d> forward(frames);
  for (size_t t = 0; t < frames; ++t) forward[t] = facing_from_across(across_for_inverse_kinematics(joints[t]));
  if (smooth_forward) forward = gaussian_filter_nearest(forward, kFacingSmoothingSigma);

  const auto& raw = Skeleton::raw_offsets();
  std::vector<PoseRotations> rotations(frames);
  for (size_t t = 0; t < frames; ++t) {
    PoseRotations& q = rotations[t];
    // The original overwrites frame 0's root rotation with the identity after
    // computing it, so the first frame's body keeps its own facing (process_file has
    // already turned it to +Z by its own across vector) and recover_from_ric, which
    // starts at the identity, reproduces the canonical joints exactly.
    q[0] = t == 0 ? Eigen::Quaterniond::Identity()
                  : rotation_between(forward[t].normalized(), Eigen::Vector3d::UnitZ());
    for (const auto& chain : Skeleton::chains()) {
      Eigen::Quaterniond accumulated = q[0];
      for (size_t i = 0; i + 1 < chain.size(); ++i) {
        const int joint = chain[i + 1];
        const Eigen::Vector3d bone = (joints[t][joint] - joints[t][chain[i]]).normalized();
        const Eigen::Quaterniond world = rotation_between(raw[joint], bone);
        q[joint] = accumulated.conjugate() * world;
        accumulated = accumulated * q[joint];
      }
    }
  }
  return rotations;
}

}  // namespace ms::motion
