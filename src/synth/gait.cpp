#include "src/synth/gait.h"

#include <cmath>

#include "src/synth/pose_math.h"

namespace ms::synth {

namespace {

// Position of a foot along the travel direction, +1 ahead and -1 behind, over one
// cycle. Stance is linear (the planted foot moves back at constant speed, so the body
// moves at constant speed); swing is the cubic Hermite back to the front whose end
// slopes equal the stance slope, so the curve is C1 at both switches.
double foot_travel(double phase, double stance_fraction) {
  const double stance_slope = -2.0 / stance_fraction;  // per unit phase
  if (phase < stance_fraction) return 1.0 + stance_slope * phase;
  const double duration = 1.0 - stance_fraction;
  const double u = (phase - stance_fraction) / duration;
  const double m = stance_slope * duration;  // slope in units of u
  const double u2 = u * u, u3 = u2 * u;
  return (2 * u3 - 3 * u2 + 1) * -1.0 + (u3 - 2 * u2 + u) * m + (-2 * u3 + 3 * u2) * 1.0 + (u3 - u2) * m;
}

// 0 in stance, a sin^2 bump over the swing.
double swing_bump(double phase, double stance_fraction) {
  return phase < stance_fraction ? 0.0 : bump((phase - stance_fraction) / (1.0 - stance_fraction));
}

void pose_leg(const GaitStyle& style, const Limbs& leg, double phase, double weight, BodyPose& pose) {
  const double along = foot_travel(phase, style.stance_fraction);
  const double lift = swing_bump(phase, style.stance_fraction);
  // Rotating about (direction x up) moves a hanging foot along the travel direction.
  const Eigen::Vector3d axis(-std::cos(style.travel_direction), 0.0, std::sin(style.travel_direction));
  pose.bone[leg.thigh] = Eigen::Quaterniond(Eigen::AngleAxisd(weight * style.leg_swing * along, axis)) *
                         rot_z(leg.side * style.stance_width) * rot_x(-weight * style.swing_hip_lift * lift);
  pose.bone[leg.shin] = rot_x(weight * (style.knee_stance + style.knee_swing * lift));
  // The heel rises just before the foot leaves the floor (toe-off).
  const double toe_off = bump((phase - (style.stance_fraction - 0.2)) / 0.3);
  level_foot(pose, leg, weight * deg(15) * toe_off);
}

}  // namespace

void apply_gait(const GaitStyle& style, double phase, double weight, BodyPose& pose) {
  const double left_phase = wrap01(phase);
  const double right_phase = wrap01(phase + 0.5);
  const double sagittal = std::cos(style.travel_direction);  // arms and twist follow forward/back travel only
  const double left_ahead = foot_travel(left_phase, style.stance_fraction);

  pose.bone[0] = rot_y(-weight * style.pelvis_twist * left_ahead * sagittal);
  pose.bone[bone::kUpperSpine] = rot_y(weight * style.pelvis_twist * left_ahead * sagittal);
  for (int spine : {bone::kLowerSpine, bone::kMiddleSpine, bone::kUpperSpine})
    pose.bone[spine] = rot_x(weight * style.trunk_lean / 3.0) * pose.bone[spine];
  pose.bone[bone::kNeck] = rot_x(-weight * style.trunk_lean * 0.5);  // eyes stay on the horizon

  pose_leg(style, kLeft, left_phase, weight, pose);
  pose_leg(style, kRight, right_phase, weight, pose);

  // Each arm swings with the opposite leg: forward when that leg is forward.
  for (const auto& [arm, opposite_phase] : {std::pair{kLeft, right_phase}, std::pair{kRight, left_phase}}) {
    const double ahead = std::cos(2.0 * kPi * opposite_phase);
    pose.bone[arm.upper_arm] = rot_x(-weight * style.arm_swing * ahead * sagittal);
    pose.bone[arm.forearm] = rot_x(-weight * style.elbow_flex);
  }
  // Of two feet in stance, the one that landed last is surely down.
  const bool left_stance = left_phase < style.stance_fraction, right_stance = right_phase < style.stance_fraction;
  if (left_stance && (!right_stance || left_phase < right_phase)) pose.planted = {0.0, 1.0, 0.0};
  else if (right_stance) pose.planted = {0.0, 0.0, 1.0};
  // Highest between foot strikes (phases 0 and 0.5), i.e. in the flight of a run.
  pose.lift = weight * style.bounce * 0.5 * (1.0 - std::cos(4.0 * kPi * (phase - 0.2)));
}

}  // namespace ms::synth
