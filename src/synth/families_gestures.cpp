// Families that stand in place and move the arms or only shift the weight: wave with
// one hand, raise both arms, stand idle.
#include <cmath>

#include "src/synth/family_motions.h"

namespace ms::synth::detail {

namespace {
constexpr double kFps = motion::kFps;
}  // namespace

Motion sample_wave(Random& random, DurationRange range, const Limbs& arm) {
  const double lead_in = random.uniform(2, 10);
  const double raise = random.uniform(8, 14);
  const double waving = random.uniform(30, 90);
  const double lower = random.uniform(8, 14);
  const double natural = lead_in + raise + waving + lower + random.uniform(4, 12);
  // The upper arm goes out and up to the side, the forearm on to near vertical, so
  // the hand is above the head; the forearm then rocks side to side.
  const double shoulder = deg(random.uniform(110, 140));
  const double elbow = deg(random.uniform(150, 170)) - shoulder;
  const double amplitude = deg(random.uniform(15, 28));
  const double hertz = random.uniform(1.5, 2.5);
  const double breath_phase = random.uniform();
  const double side = arm.side;
  return fit_timeline(natural, range, [=](double frame) {
    BodyPose pose;
    relax_arms(pose, deg(10));
    const double up = window(frame, lead_in, lead_in + raise, lead_in + raise + waving,
                             lead_in + raise + waving + lower);
    const double rock = std::sin(2.0 * kPi * hertz * (frame - lead_in - raise) / kFps);
    pose.bone[arm.upper_arm] = rot_z(side * shoulder * up) * rot_x(-deg(10) * up);
    pose.bone[arm.forearm] = rot_z(side * (elbow + amplitude * rock) * up) * rot_x(-deg(10) * (1.0 - up));
    pose.bone[bone::kUpperSpine] = rot_z(-side * deg(2) * up);  // lean away from the raised arm
    add_breathing(pose, frame, breath_phase);
    return pose;
  });
}

Motion sample_raise_both_arms(Random& random, DurationRange range) {
  const int repetitions = random.chance(0.35) ? 2 : 1;
  const double lead_in = random.uniform(3, 10);
  struct Lift {
    double start, up, hold, down;
  };
  std::vector<Lift> lifts;
  double time = lead_in;
  for (int r = 0; r < repetitions; ++r) {
    if (r > 0) time += random.uniform(4, 10);
    Lift lift{time, random.uniform(10, 16), random.uniform(8, 30), random.uniform(10, 16)};
    lifts.push_back(lift);
    time += lift.up + lift.hold + lift.down;
  }
  const double natural = time + random.uniform(3, 10);
  const double angle = deg(random.uniform(150, 172));
  // The plane the arms rise in: 0 straight out to the sides, 90 degrees in front.
  const double plane = deg(random.uniform(0, 90));
  const double elbow = deg(random.uniform(5, 15));
  const double breath_phase = random.uniform();
  return fit_timeline(natural, range, [=](double frame) {
    BodyPose pose;
    double up = 0.0;
    for (const Lift& l : lifts)
      up += window(frame, l.start, l.start + l.up, l.start + l.up + l.hold, l.start + l.up + l.hold + l.down);
    for (const Limbs& arm : {kLeft, kRight}) {
      const Eigen::Vector3d axis =
          (std::cos(plane) * arm.side * Eigen::Vector3d::UnitZ() - std::sin(plane) * Eigen::Vector3d::UnitX())
              .normalized();
      pose.bone[arm.upper_arm] = Eigen::Quaterniond(Eigen::AngleAxisd(angle * up, axis));
      pose.bone[arm.forearm] = rot_x(-elbow);
    }
    pose.bone[bone::kMiddleSpine] = rot_x(-deg(3) * up);  // the back arches a little
    add_breathing(pose, frame, breath_phase);
    return pose;
  });
}

Motion sample_stand_idle(Random& random, DurationRange range) {
  const double sway = deg(random.uniform(2, 4));
  const double sway_hertz = random.uniform(0.1, 0.25);
  const double look = deg(random.uniform(5, 25));
  const double look_hertz = random.uniform(0.08, 0.2);
  const double elbow = deg(random.uniform(8, 18));
  const double sway_phase = random.uniform(), look_phase = random.uniform(), breath_phase = random.uniform();
  Motion motion;
  motion.frames = random.integer(range.min_frames, range.max_frames);
  motion.pose = [=](double frame) {
    BodyPose pose;
    const double seconds = frame / kFps;
    // Weight shifting: both legs lean the same way, so the pelvis moves over one foot.
    const double shift = sway * std::sin(2.0 * kPi * (sway_hertz * seconds + sway_phase));
    pose.bone[kLeft.thigh] = rot_z(shift);
    pose.bone[kRight.thigh] = rot_z(shift);
    level_foot(pose, kLeft);
    level_foot(pose, kRight);
    pose.bone[bone::kNeck] = rot_y(look * std::sin(2.0 * kPi * (look_hertz * seconds + look_phase)));
    relax_arms(pose, elbow);
    for (const Limbs& arm : {kLeft, kRight})
      pose.bone[arm.upper_arm] = rot_x(deg(2) * std::sin(2.0 * kPi * (sway_hertz * seconds + sway_phase) + arm.side));
    add_breathing(pose, frame, breath_phase);
    return pose;
  };
  return motion;
}

}  // namespace ms::synth::detail
