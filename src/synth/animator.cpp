#include "src/synth/animator.h"

#include <limits>

#include "src/synth/pose_math.h"

namespace ms::synth {

namespace {

using motion::kJoints;
using motion::Skeleton;

// Direction of every bone in the natural standing pose, body frame (X left, Y up,
// Z forward). Symmetric values close to a real standing frame of HumanML3D
// (joints/000021.npy frame 0): hips below and beside the pelvis, spine slightly
// S-curved, toes pointing forward and down, shoulders out to the sides, arms hanging
// with the elbows a little bent. Skeleton::raw_offsets alone would put the
// shoulders inside the chest and the head in front of the neck.
const std::array<Eigen::Vector3d, kJoints> kStandingDirections = {{
    {0, 0, 0},                                           // 0 root (no bone)
    {0.55, -0.83, -0.05},  {-0.55, -0.83, -0.05},        // 1, 2 pelvis to hips
    {0, 0.95, -0.30},                                    // 3 lower spine
    {0.05, -1, 0.01},      {-0.05, -1, 0.01},            // 4, 5 thighs
    {0, 0.98, 0.18},                                     // 6 middle spine
    {-0.03, -1, -0.06},    {0.03, -1, -0.06},            // 7, 8 shins
    {0, 1, 0.05},                                        // 9 upper spine
    {0.15, -0.40, 0.90},   {-0.15, -0.40, 0.90},         // 10, 11 feet
    {0, 1, 0.02},                                        // 12 neck
    {0.55, 0.83, -0.08},   {-0.55, 0.83, -0.08},         // 13, 14 collars
    {0, 0.72, 0.69},                                     // 15 head
    {0.97, -0.10, -0.15},  {-0.97, -0.10, -0.15},        // 16, 17 clavicles
    {0.10, -0.99, -0.03},  {-0.10, -0.99, -0.03},        // 18, 19 upper arms
    {0.08, -0.96, 0.25},   {-0.08, -0.96, 0.25},         // 20, 21 forearms
}};

// Rotation taking each raw offset onto its standing direction: the standing pose is
// then the identity of BodyPose, so families author plain anatomical angles.
const std::array<Eigen::Quaterniond, kJoints>& standing_rotations() {
  static const std::array<Eigen::Quaterniond, kJoints> rotations = [] {
    std::array<Eigen::Quaterniond, kJoints> r;
    r[0] = Eigen::Quaterniond::Identity();
    for (int j = 1; j < kJoints; ++j)
      r[j] = Eigen::Quaterniond::FromTwoVectors(Skeleton::raw_offsets()[j], kStandingDirections[j].normalized());
    return r;
  }();
  return rotations;
}

double lowest_foot_height(const motion::JointPositions& joints) {
  double lowest = std::numeric_limits<double>::infinity();
  for (int j : joint::kFeet) lowest = std::min(lowest, joints[j].y());
  return lowest;
}

// The lower of the two joints (ankle, toe) of the given feet.
int lowest_of(const motion::JointPositions& joints, std::initializer_list<int> candidates) {
  int lowest = *candidates.begin();
  for (int j : candidates)
    if (joints[j].y() < joints[lowest].y()) lowest = j;
  return lowest;
}

// Root XZ displacement from frame `now` to `next` that keeps the planted foot in
// place: as much as the leg moves that foot relative to the root, the other way.
Eigen::Vector3d planted_foot_step(const motion::JointPositions& now, const motion::JointPositions& next,
                                  const Planting& planted) {
  const auto [left_ankle, left_toe] = Skeleton::kFootLeft;
  const auto [right_ankle, right_toe] = Skeleton::kFootRight;
  const std::pair<double, int> anchors[] = {
      {planted.lowest, lowest_of(now, {left_ankle, left_toe, right_ankle, right_toe})},
      {planted.left, lowest_of(now, {left_ankle, left_toe})},
      {planted.right, lowest_of(now, {right_ankle, right_toe})},
  };
  Eigen::Vector3d step = Eigen::Vector3d::Zero();
  for (const auto& [weight, anchor] : anchors) step += weight * (now[anchor] - next[anchor]);
  step.y() = 0.0;
  return step;
}

}  // namespace

motion::PoseRotations to_pose_rotations(const BodyPose& pose, const Eigen::Quaterniond& root) {
  // frame[j]: the animation frame that bone j's children inherit; global[j]: the
  // bone's world rotation, which also carries the standing-pose correction.
  std::array<Eigen::Quaterniond, kJoints> frame, global;
  frame[0] = global[0] = root * pose.bone[0];
  const auto& parents = Skeleton::parents();
  for (int j = 1; j < kJoints; ++j) {  // every parent precedes its children in SMPL order
    frame[j] = frame[parents[j]] * pose.bone[j];
    global[j] = frame[j] * standing_rotations()[j];
  }
  // HumanML3D accumulates rotations per chain starting from the root's, even for the
  // arm chains that hang off the upper spine: each entry is the step from the
  // previous bone of its chain.
  motion::PoseRotations rotations;
  rotations[0] = global[0].normalized();
  for (const auto& chain : Skeleton::chains()) {
    Eigen::Quaterniond accumulated = rotations[0];
    for (size_t i = 1; i < chain.size(); ++i) {
      rotations[chain[i]] = (accumulated.conjugate() * global[chain[i]]).normalized();
      accumulated = global[chain[i]];
    }
  }
  return rotations;
}

double standing_root_height() {
  static const double height = [] {
    const auto joints = motion::forward_kinematics_positions(
        {to_pose_rotations(BodyPose(), Eigen::Quaterniond::Identity())}, {Eigen::Vector3d::Zero()});
    return -lowest_foot_height(joints[0]);
  }();
  return height;
}

motion::JointMatrix animate(const std::vector<BodyPose>& poses, double initial_heading) {
  const size_t frames = poses.size();
  // The body posed in place (no heading, root at the origin) tells where the feet are
  // relative to the root; forward kinematics is translation-equivariant, so the root
  // trajectory can be worked out from it and then applied.
  std::vector<motion::PoseRotations> body_rotations(frames);
  for (size_t t = 0; t < frames; ++t) body_rotations[t] = to_pose_rotations(poses[t], Eigen::Quaterniond::Identity());
  const auto body = motion::forward_kinematics_positions(body_rotations,
                                                         std::vector<Eigen::Vector3d>(frames, Eigen::Vector3d::Zero()));

  std::vector<motion::PoseRotations> rotations(frames);
  std::vector<Eigen::Vector3d> roots(frames);
  double heading = initial_heading;
  Eigen::Vector3d ground_position = Eigen::Vector3d::Zero();  // root XZ, y unused
  for (size_t t = 0; t < frames; ++t) {
    const BodyPose& pose = poses[t];
    const double foot_height = lowest_foot_height(body[t]);
    // Supported: the lowest foot touches the floor. Airborne: the standing height,
    // so tucking the legs in flight lifts the feet rather than dropping the body.
    const double height = pose.support * -foot_height + (1.0 - pose.support) * standing_root_height() + pose.lift;
    const Eigen::Quaterniond facing = rot_y(heading);
    roots[t] = Eigen::Vector3d(ground_position.x(), height, ground_position.z());
    rotations[t] = to_pose_rotations(pose, facing);
    if (t + 1 == frames) break;
    // The supporting foot keeps its place on the floor, so the travelled distance
    // agrees with the steps and the feet do not skate.
    const Eigen::Vector3d step = pose.support * planted_foot_step(body[t], body[t + 1], pose.planted) +
                                 Eigen::Vector3d(pose.drift.x(), 0.0, pose.drift.y());
    ground_position += facing * step;
    heading += pose.turn;
  }
  return motion::forward_kinematics(rotations, roots);
}

}  // namespace ms::synth
