// How HumanML3D derives the direction a pose faces: the up axis crossed with an
// "across the body" vector built from the hips and shoulders (Skeleton::kFaceJoints).
#pragma once
#include "src/motion/skeleton.h"

namespace ms::motion {

// process_file's across vector: (right hip - left hip) + (right shoulder - left
// shoulder). It points to the body's right (-X for a body facing +Z).
inline Eigen::Vector3d across_for_alignment(const JointPositions& joints) {
  const auto& [r_hip, l_hip, r_shoulder, l_shoulder] = Skeleton::kFaceJoints;
  return (joints[r_hip] - joints[l_hip]) + (joints[r_shoulder] - joints[l_shoulder]);
}

// inverse_kinematics_np's across vector. It unpacks the same four face joints as
// `l_hip, r_hip, sdr_r, sdr_l`, so its hip term has the opposite sign of
// process_file's: (left hip - right hip) + (right shoulder - left shoulder). The two
// terms partly cancel and the result points right only because the shoulders are
// wider apart than the hips. Every HumanML3D feature was computed this way, so it is
// kept.
inline Eigen::Vector3d across_for_inverse_kinematics(const JointPositions& joints) {
  const auto& [r_hip, l_hip, r_shoulder, l_shoulder] = Skeleton::kFaceJoints;
  return (joints[l_hip] - joints[r_hip]) + (joints[r_shoulder] - joints[l_shoulder]);
}

// Up x unit(across): horizontal, of length < 1 when `across` is not horizontal. Left
// unnormalised because inverse kinematics smooths it over time before normalising.
inline Eigen::Vector3d facing_from_across(const Eigen::Vector3d& across) {
  return Eigen::Vector3d::UnitY().cross(across.normalized());
}

}  // namespace ms::motion
