// One frame of a procedural motion as the families author it: anatomical rotations
// of the bones relative to a natural standing pose, plus how the root should move.
// The animator (animator.h) turns a sequence of these into HumanML3D joint positions.
#pragma once
#include <Eigen/Geometry>
#include <array>

#include "src/motion/skeleton.h"

namespace ms::synth {

// Bones are named by the SMPL joint they end at (HumanML3D's convention), so the
// rotation of `thigh` is what an animator calls the hip joint, `shin` the knee,
// `foot` the ankle, `upper_arm` the shoulder and `forearm` the elbow.
struct Limbs {
  int pelvis_to_hip, thigh, shin, foot;
  int clavicle, upper_arm, forearm;
  double side;  // +1 for the body's left (+X), -1 for its right
};
constexpr Limbs kLeft{1, 4, 7, 10, 16, 18, 20, +1.0};
constexpr Limbs kRight{2, 5, 8, 11, 17, 19, 21, -1.0};

namespace bone {
constexpr int kPelvis = 0;  // the root: the pelvis's own tilt/twist (heading is separate)
constexpr int kLowerSpine = 3;
constexpr int kMiddleSpine = 6;
constexpr int kUpperSpine = 9;
constexpr int kNeck = 12;
constexpr int kHead = 15;
}  // namespace bone

namespace joint {
constexpr int kHead = 15;
constexpr int kLeftShoulder = 16;
constexpr int kRightShoulder = 17;
constexpr int kLeftWrist = 20;
constexpr int kRightWrist = 21;
constexpr std::array<int, 4> kFeet = {7, 10, 8, 11};  // ankles and toes, both sides
}  // namespace joint

// Which foot holds its place on the floor while the root moves over it, as weights
// summing to 1: the lowest foot, the left or the right one. A gait knows its stance
// foot; the lowest foot is not always it (the toes of the foot about to lift point
// down and can reach lower). Weights rather than a choice let a transition between
// two gaits hand the support over gradually instead of jerking the root.
struct Planting {
  double lowest = 1.0, left = 0.0, right = 0.0;
};

struct BodyPose {
  // Rotation of each bone in its parent bone's frame; all identity = the natural
  // standing pose of animator.h (arms hanging, legs straight, facing +Z).
  std::array<Eigen::Quaterniond, motion::kJoints> bone;
  // Heading change from this frame to the next (rad, + turns left).
  double turn = 0.0;
  // Root XZ displacement to the next frame that the feet do not explain (a jump's
  // flight), in the body frame: x = left, y = forward (m/frame).
  Eigen::Vector2d drift = Eigen::Vector2d::Zero();
  // Root height above what the feet give (m): a jump's flight, a run's bounce.
  double lift = 0.0;
  // 1: the lowest foot is on the floor and holds its place (the root moves with it);
  // 0: airborne, the root follows drift and lift alone.
  double support = 1.0;
  Planting planted;

  BodyPose() { bone.fill(Eigen::Quaterniond::Identity()); }
};

// The pose a fraction `weight` of the way from `a` to `b` (bones slerped).
BodyPose blend(const BodyPose& a, const BodyPose& b, double weight);

// Sets `limbs.foot` so the foot keeps its standing orientation relative to the
// heading (flat on the floor) whatever the pelvis and leg above it do, then pitches
// it by `extra_pitch` (rad, + points the toes down).
void level_foot(BodyPose& pose, const Limbs& limbs, double extra_pitch = 0.0);

}  // namespace ms::synth
