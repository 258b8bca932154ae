// The HumanML3D 22-joint skeleton (SMPL joint order) and kinematics on it.
// Coordinates: Y up, the body faces +Z, its left is +X. Frames at 20 fps.
#pragma once
#include <Eigen/Core>
#include <Eigen/Geometry>
#include <array>
#include <vector>

namespace ms::motion {

constexpr int kJoints = 22;
constexpr int kFeatureDim = 263;  // 4 + 21*3 + 21*6 + 22*3 + 4
constexpr double kFps = 20.0;

// Per-frame joint positions, one row a frame: x0 y0 z0 x1 y1 z1 ... (T x 66). As a
// .npy file this is (T, 22, 3).
using JointMatrix = Eigen::Matrix<float, Eigen::Dynamic, kJoints * 3, Eigen::RowMajor>;
// Per-frame HumanML3D features (T x 263), layout in features.h.
using FeatureMatrix = Eigen::Matrix<float, Eigen::Dynamic, kFeatureDim, Eigen::RowMajor>;

// Rotation of every joint in one frame, HumanML3D convention: entry j rotates the
// bone that ends at joint j relative to its chain's accumulated rotation; entry 0 is
// the root (body yaw). Quaternions are unit, Eigen's (w, x, y, z).
using PoseRotations = std::array<Eigen::Quaterniond, kJoints>;

struct Skeleton {
  // Kinematic chains of HumanML3D (t2m_kinematic_chain).
  static const std::vector<std::vector<int>>& chains();
  // Parent of each joint (-1 for the root).
  static const std::array<int, kJoints>& parents();
  // Unit rest direction of the bone ending at each joint (t2m_raw_offsets).
  static const std::array<Eigen::Vector3d, kJoints>& raw_offsets();
  // Bone lengths (m) of HumanML3D's target skeleton (frame 0 of joints/000021.npy),
  // the skeleton every clip is retargeted to; entry 0 is 0.
  static const std::array<double, kJoints>& target_bone_lengths();
  // Joints whose across-vector defines facing: right hip, left hip, right shoulder,
  // left shoulder.
  static constexpr std::array<int, 4> kFaceJoints = {2, 1, 17, 16};
  static constexpr std::array<int, 2> kFootLeft = {7, 10};
  static constexpr std::array<int, 2> kFootRight = {8, 11};
};

// Forward kinematics (HumanML3D's forward_kinematics_np): positions of all joints
// from per-frame rotations and root positions, with the given bone lengths.
JointMatrix forward_kinematics(const std::vector<PoseRotations>& rotations,
                               const std::vector<Eigen::Vector3d>& root_positions,
                               const std::array<double, kJoints>& bone_lengths =
                                   Skeleton::target_bone_lengths());

// One frame of joint positions in double precision, the working type of the
// kinematics (JointMatrix is the float storage type).
using JointPositions = std::array<Eigen::Vector3d, kJoints>;

std::vector<JointPositions> to_joint_positions(const JointMatrix& joints);
JointMatrix to_joint_matrix(const std::vector<JointPositions>& positions);

// forward_kinematics without the final rounding to float.
std::vector<JointPositions> forward_kinematics_positions(
    const std::vector<PoseRotations>& rotations, const std::vector<Eigen::Vector3d>& root_positions,
    const std::array<double, kJoints>& bone_lengths = Skeleton::target_bone_lengths());

// Inverse kinematics (HumanML3D's inverse_kinematics_np). The root rotation turns the
// facing direction onto +Z; with smooth_forward the facing is first Gaussian-smoothed
// over time (sigma 20 frames). Frame 0's root rotation is the identity. Every other
// entry is the minimal rotation taking the raw offset onto the bone, relative to the
// previous bone of its chain (the chain's first bone: relative to the root). Feeding
// the result to forward_kinematics with the joints' own bone lengths gives the joints
// back. A zero-length bone, or one pointing exactly against its raw offset, gives NaN
// as in the original.
std::vector<PoseRotations> inverse_kinematics(const std::vector<JointPositions>& joints,
                                              bool smooth_forward);

}  // namespace ms::motion
