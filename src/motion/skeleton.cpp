#include "src/motion/skeleton.h"

#include <stdexcept>
#include <string>

namespace ms::motion {

const std::vector<std::vector<int>>& Skeleton::chains() {
  // paramUtil.t2m_kinematic_chain: right leg, left leg, spine to head, right arm, left
  // arm. The arms hang off joint 9 (spine3) but, like every chain, start their
  // rotation from the root's (see forward_kinematics).
  static const std::vector<std::vector<int>> kChains = {
      {0, 2, 5, 8, 11}, {0, 1, 4, 7, 10}, {0, 3, 6, 9, 12, 15}, {9, 14, 17, 19, 21}, {9, 13, 16, 18, 20}};
  return kChains;
}

const std::array<int, kJoints>& Skeleton::parents() {
  static const std::array<int, kJoints> kParents = [] {
    std::array<int, kJoints> parents{};
    parents[0] = -1;
    for (const auto& chain : chains())
      for (size_t i = 1; i < chain.size(); ++i) parents[chain[i]] = chain[i - 1];
    return parents;
  }();
  return kParents;
}

const std::array<Eigen::Vector3d, kJoints>& Skeleton::raw_offsets() {
  // paramUtil.t2m_raw_offsets.
  static const std::array<Eigen::Vector3d, kJoints> kRawOffsets = {{
      {0, 0, 0},  {1, 0, 0},  {-1, 0, 0}, {0, 1, 0},  {0, -1, 0}, {0, -1, 0}, {0, 1, 0},  {0, -1, 0},
      {0, -1, 0}, {0, 1, 0},  {0, 0, 1},  {0, 0, 1},  {0, 1, 0},  {1, 0, 0},  {-1, 0, 0}, {0, 0, 1},
      {0, -1, 0}, {0, -1, 0}, {0, -1, 0}, {0, -1, 0}, {0, -1, 0}, {0, -1, 0},
  }};
  return kRawOffsets;
}

const std::array<double, kJoints>& Skeleton::target_bone_lengths() {
  // |joint - parent| in frame 0 of HumanML3D's joints/000021.npy, the example_id that
  // motion_representation uses as tgt_offsets; computed with numpy in float64 from
  // shared/data/tmr/src/guofeats/skeleton_example_h3d.npy (that frame). The bone
  // lengths of every frame of new_joints/012314.npy and 000000.npy agree within 1.2e-6.
  static const std::array<double, kJoints> kLengths = {
      0.0,
      0.10307396801404012, 0.10988336793155128, 0.13156824272391562, 0.39362320104637244,
      0.3901882263567628,  0.14319021469648505, 0.43243308125288354, 0.4256433445515134,
      0.057364735143330216, 0.14338181866410357, 0.1494190728208926, 0.2193600528916467,
      0.137486767617009,   0.1433828328285533,  0.10303921946937832, 0.13161404584007272,
      0.12298437803931866, 0.2568400048098033,  0.2630917441711329,  0.2660117216252147,
      0.2698764031509594,
  };
  return kLengths;
}

std::vector<JointPositions> to_joint_positions(const JointMatrix& joints) {
  std::vector<JointPositions> positions(joints.rows());
  for (Eigen::Index t = 0; t < joints.rows(); ++t)
    for (int j = 0; j < kJoints; ++j)
      positions[t][j] = joints.block<1, 3>(t, 3 * j).transpose().cast<double>();
  return positions;
}

JointMatrix to_joint_matrix(const std::vector<JointPositions>& positions) {
  JointMatrix joints(positions.size(), kJoints * 3);
  for (size_t t = 0; t < positions.size(); ++t)
    for (int j = 0; j < kJoints; ++j)
      joints.block<1, 3>(t, 3 * j) = positions[t][j].transpose().cast<float>();
  return joints;
}

std::vector<JointPositions> forward_kinematics_positions(const std::vector<PoseRotations>& rotations,
                                                         const std::vector<Eigen::Vector3d>& root_positions,
                                                         const std::array<double, kJoints>& bone_lengths) {
  if (rotations.size() != root_positions.size())
    throw std::invalid_argument("forward_kinematics: " + std::to_string(rotations.size()) +
                                " rotation frames but " + std::to_string(root_positions.size()) +
                                " root positions");
  const auto& raw = Skeleton::raw_offsets();
  std::vector<JointPositions> positions(rotations.size());
  for (size_t t = 0; t < rotations.size(); ++t) {
    const PoseRotations& q = rotations[t];
    JointPositions& joints = positions[t];
    joints[0] = root_positions[t];
    for (const auto& chain : Skeleton::chains()) {
      Eigen::Quaterniond accumulated = q[0];
      for (size_t i = 1; i < chain.size(); ++i) {
        const int joint = chain[i];
        accumulated = accumulated * q[joint];
        joints[joint] = joints[chain[i - 1]] + accumulated * (raw[joint] * bone_lengths[joint]);
      }
    }
  }
  return positions;
}

JointMatrix forward_kinematics(const std::vector<PoseRotations>& rotations,
                               const std::vector<Eigen::Vector3d>& root_positions,
                               const std::array<double, kJoints>& bone_lengths) {
  return to_joint_matrix(forward_kinematics_positions(rotations, root_positions, bone_lengths));
}

}  // namespace ms::motion
