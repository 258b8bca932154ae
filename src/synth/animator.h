// From authored poses to joint positions on HumanML3D's target skeleton: the natural
// standing pose, conversion to HumanML3D's per-chain rotations, forward kinematics,
// and the root trajectory (heading integrated, the supporting foot held in place,
// the lowest foot on the floor).
#pragma once
#include <vector>

#include "src/motion/skeleton.h"
#include "src/synth/body_pose.h"

namespace ms::synth {

// HumanML3D rotations (motion::PoseRotations convention) of `pose` with the whole
// body turned by `root` (the heading).
motion::PoseRotations to_pose_rotations(const BodyPose& pose, const Eigen::Quaterniond& root);

// Root height of the natural standing pose with the lowest foot joint on the floor.
double standing_root_height();

// World joint positions of every frame, starting at the origin with the given
// heading (rad about +Y; 0 faces +Z). Bone lengths are the target skeleton's.
motion::JointMatrix animate(const std::vector<BodyPose>& poses, double initial_heading);

}  // namespace ms::synth
