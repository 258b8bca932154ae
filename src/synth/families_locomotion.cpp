// Families that travel or turn on their feet: walk forward/backward, run, side step,
// turn in place, spin.
#include <cmath>

#include "src/synth/family_motions.h"

namespace ms::synth::detail {

namespace {

constexpr double kFps = motion::kFps;

// A gait that runs for the whole clip (and beyond it, for blending), at a constant
// turn rate: the shape of every travelling family.
Motion steady_gait(Random& random, DurationRange range, const GaitStyle& style, double cycles_per_second,
                   double turn_degrees_per_second, double arm_abduction = 0.0) {
  const double start_phase = random.uniform();
  const double breath_phase = random.uniform();
  Motion motion;
  motion.frames = random.integer(range.min_frames, range.max_frames);
  motion.pose = [=](double frame) {
    BodyPose pose;
    apply_gait(style, start_phase + cycles_per_second * frame / kFps, 1.0, pose);
    for (const Limbs& arm : {kLeft, kRight})
      pose.bone[arm.upper_arm] = rot_z(arm.side * arm_abduction) * pose.bone[arm.upper_arm];
    add_breathing(pose, frame, breath_phase);
    pose.turn = deg(turn_degrees_per_second) / kFps;
    return pose;
  };
  return motion;
}

// Heading follows a smoothstep from 0 to `angle` over [start, start + duration]:
// the turn rate (its derivative) for `frame`, and how busy the turn is (0..1).
struct TurnProfile {
  double start, duration, angle;
  double rate(double frame) const {
    const double v = (frame - start) / duration;
    return (v <= 0.0 || v >= 1.0) ? 0.0 : angle * 6.0 * v * (1.0 - v) / duration;
  }
  double effort(double frame) const {
    const double v = (frame - start) / duration;
    return (v <= 0.0 || v >= 1.0) ? 0.0 : 4.0 * v * (1.0 - v);
  }
};

// Stepping on the spot while the heading turns, the head and chest leading; the
// shared body of turn and spin. `arm_raise` > 0 spreads the arms for the turn.
Motion turn_on_the_spot(Random& random, DurationRange range, const TurnProfile& turn, double lead_in,
                        double natural_frames, const GaitStyle& style, double cycles_per_second,
                        double arm_raise) {
  const double start_phase = random.uniform();
  const double breath_phase = random.uniform();
  const double direction = turn.angle > 0 ? 1.0 : -1.0;
  return fit_timeline(natural_frames, range, [=](double frame) {
    BodyPose pose;
    const double stepping = window(frame, lead_in - 4, lead_in + 2, lead_in + turn.duration - 2,
                                   lead_in + turn.duration + 4);
    apply_gait(style, start_phase + cycles_per_second * frame / kFps, stepping, pose);
    for (const Limbs& arm : {kLeft, kRight})
      pose.bone[arm.upper_arm] = rot_z(arm.side * arm_raise * stepping) * pose.bone[arm.upper_arm];
    const double lead = turn.effort(frame);
    pose.bone[bone::kUpperSpine] = rot_y(direction * deg(8) * lead) * pose.bone[bone::kUpperSpine];
    pose.bone[bone::kNeck] = rot_y(direction * deg(14) * lead) * pose.bone[bone::kNeck];
    add_breathing(pose, frame, breath_phase);
    pose.turn = turn.rate(frame);
    return pose;
  });
}

}  // namespace

Motion sample_walk(Random& random, DurationRange range, bool backward) {
  GaitStyle style;
  double cadence;
  if (!backward) {
    cadence = random.uniform(0.8, 1.05);
    style.leg_swing = deg(random.uniform(16, 25));
    style.knee_stance = deg(random.uniform(4, 10));
    style.knee_swing = deg(random.uniform(50, 62));
    style.swing_hip_lift = deg(random.uniform(3, 8));
    style.arm_swing = deg(random.uniform(8, 22));
    style.elbow_flex = deg(random.uniform(10, 25));
    style.trunk_lean = deg(random.uniform(1, 5));
    style.pelvis_twist = deg(random.uniform(3, 6));
  } else {
    // Backward steps are shorter and slower, the arms nearly still.
    style.travel_direction = kPi;
    cadence = random.uniform(0.6, 0.85);
    style.leg_swing = deg(random.uniform(12, 18));
    style.knee_stance = deg(random.uniform(5, 10));
    style.knee_swing = deg(random.uniform(40, 52));
    style.swing_hip_lift = deg(random.uniform(5, 10));
    style.arm_swing = deg(random.uniform(4, 10));
    style.elbow_flex = deg(random.uniform(10, 20));
    style.trunk_lean = deg(random.uniform(-1, 3));
    style.pelvis_twist = deg(2);
  }
  return steady_gait(random, range, style, cadence, random.uniform(-6, 6));
}

Motion sample_run(Random& random, DurationRange range) {
  GaitStyle style;
  style.stance_fraction = 0.5;
  style.leg_swing = deg(random.uniform(28, 36));
  style.knee_stance = deg(random.uniform(15, 25));
  style.knee_swing = deg(random.uniform(85, 105));
  style.swing_hip_lift = deg(random.uniform(10, 20));
  style.stance_width = deg(1);
  style.arm_swing = deg(random.uniform(25, 40));
  style.elbow_flex = deg(random.uniform(80, 100));
  style.trunk_lean = deg(random.uniform(8, 14));
  style.pelvis_twist = deg(random.uniform(5, 8));
  style.bounce = random.uniform(0.03, 0.06);
  const double cadence = random.uniform(1.3, 1.55);
  return steady_gait(random, range, style, cadence, random.uniform(-4, 4));
}

Motion sample_side_step(Random& random, DurationRange range, const Limbs& leading) {
  GaitStyle style;
  style.travel_direction = leading.side * kPi / 2;
  // Small lateral swing on a wide stance, so the feet never cross.
  style.leg_swing = deg(random.uniform(5, 7.5));
  style.stance_width = deg(random.uniform(3, 5));
  style.knee_stance = deg(random.uniform(3, 8));
  style.knee_swing = deg(random.uniform(25, 40));
  style.swing_hip_lift = deg(random.uniform(6, 12));
  style.elbow_flex = deg(random.uniform(10, 25));
  style.trunk_lean = deg(random.uniform(0, 3));
  const double cadence = random.uniform(0.55, 0.8);
  return steady_gait(random, range, style, cadence, 0.0, deg(random.uniform(5, 12)));
}

Motion sample_turn(Random& random, DurationRange range, double direction) {
  const double angle = deg(random.uniform(70, 180));
  const double speed = deg(random.uniform(60, 120));  // rad/s on average
  const double lead_in = random.uniform(3, 10);
  const TurnProfile turn{lead_in, kFps * angle / speed, direction * angle};
  const double natural = lead_in + turn.duration + random.uniform(5, 15);
  GaitStyle style;
  style.knee_stance = deg(3);
  style.knee_swing = deg(random.uniform(30, 45));
  style.swing_hip_lift = deg(random.uniform(15, 25));
  style.elbow_flex = deg(random.uniform(10, 20));
  return turn_on_the_spot(random, range, turn, lead_in, natural, style, random.uniform(0.9, 1.2), 0.0);
}

Motion sample_spin(Random& random, DurationRange range) {
  const double direction = random.sign();
  const double angle = deg(random.uniform(320, 400));
  const double speed = deg(random.uniform(250, 400));
  const double lead_in = random.uniform(5, 15);
  const TurnProfile turn{lead_in, kFps * angle / speed, direction * angle};
  const double natural = lead_in + turn.duration + random.uniform(8, 20);
  GaitStyle style;
  style.knee_stance = deg(5);
  style.knee_swing = deg(random.uniform(35, 45));
  style.swing_hip_lift = deg(random.uniform(15, 25));
  style.elbow_flex = deg(20);
  return turn_on_the_spot(random, range, turn, lead_in, natural, style, random.uniform(1.4, 1.8),
                          deg(random.uniform(40, 80)));
}

}  // namespace ms::synth::detail
