#include "src/synth/body_pose.h"

namespace ms::synth {

BodyPose blend(const BodyPose& a, const BodyPose& b, double weight) {
  BodyPose out;
  for (int j = 0; j < motion::kJoints; ++j) out.bone[j] = a.bone[j].slerp(weight, b.bone[j]);
  out.turn = a.turn + weight * (b.turn - a.turn);
  out.drift = a.drift + weight * (b.drift - a.drift);
  out.lift = a.lift + weight * (b.lift - a.lift);
  out.support = a.support + weight * (b.support - a.support);
  out.planted.lowest = a.planted.lowest + weight * (b.planted.lowest - a.planted.lowest);
  out.planted.left = a.planted.left + weight * (b.planted.left - a.planted.left);
  out.planted.right = a.planted.right + weight * (b.planted.right - a.planted.right);
  return out;
}

void level_foot(BodyPose& pose, const Limbs& limbs, double extra_pitch) {
  const Eigen::Quaterniond above = pose.bone[0] * pose.bone[limbs.pelvis_to_hip] * pose.bone[limbs.thigh] *
                                   pose.bone[limbs.shin];
  pose.bone[limbs.foot] =
      (above.conjugate() * Eigen::Quaterniond(Eigen::AngleAxisd(extra_pitch, Eigen::Vector3d::UnitX()))).normalized();
}

}  // namespace ms::synth
