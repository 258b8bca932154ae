// Families driven by the legs in place: jump, kick, squat, sit down and stand up.
#include <cmath>

#include "src/synth/family_motions.h"

namespace ms::synth::detail {

namespace {

constexpr double kGravity = 9.81;  // m/s^2
constexpr double kFps = motion::kFps;

// Bends both legs by `level` (0 standing .. 1 at the given angles) and leans the
// trunk forward by `lean` (rad) to keep the balance over the feet.
void crouch(BodyPose& pose, double level, double hip_flex, double knee_flex, double lean, double width = 0.0) {
  for (const Limbs& leg : {kLeft, kRight}) {
    pose.bone[leg.thigh] = rot_z(leg.side * width) * rot_x(-hip_flex * level);
    pose.bone[leg.shin] = rot_x(knee_flex * level);
  }
  for (int spine : {bone::kLowerSpine, bone::kMiddleSpine, bone::kUpperSpine})
    pose.bone[spine] = rot_x(lean / 3.0) * pose.bone[spine];
  pose.bone[bone::kNeck] = rot_x(-lean * 0.5) * pose.bone[bone::kNeck];  // keep looking ahead
}

}  // namespace

Motion sample_jump(Random& random, DurationRange range) {
  // Key times of one jump, frames from its start: crouched, take-off, landing,
  // deepest landing bend, standing again.
  struct Jump {
    double start, crouched, takeoff, landing, absorbed, recovered;
    double height, distance, depth;
  };
  const int count = random.chance(0.5) ? 1 : (random.chance(0.6) ? 2 : 3);
  std::vector<Jump> jumps;
  double time = random.uniform(4, 12);
  for (int i = 0; i < count; ++i) {
    Jump j;
    j.height = random.uniform(0.12, 0.4);
    j.distance = random.uniform(0.0, 0.3);
    j.depth = random.uniform(0.7, 1.0);
    j.start = time;
    j.crouched = time + random.uniform(6, 9);
    j.takeoff = j.crouched + random.uniform(2.5, 3.5);
    j.landing = j.takeoff + kFps * 2.0 * std::sqrt(2.0 * j.height / kGravity);  // ballistic flight time
    j.absorbed = j.landing + random.uniform(5, 7);
    j.recovered = j.absorbed + random.uniform(6, 9);
    jumps.push_back(j);
    time = j.recovered;
  }
  const double natural = time + random.uniform(6, 14);
  const double breath_phase = random.uniform();
  return fit_timeline(natural, range, [=](double frame) {
    BodyPose pose;
    double bend = 0, arm_back = 0, toe_point = 0, airborne = 0, tuck = 0;
    for (const Jump& j : jumps) {
      const double flight = j.landing - j.takeoff;
      // The legs straighten faster and faster up to the take-off, so the body leaves
      // the floor with the speed the flight starts with, and bend at once on landing.
      bend += j.depth * (ramp(frame, j.start, j.crouched) * (1.0 - ease_in(frame, j.crouched, j.takeoff)) +
                         0.6 * ease_out(frame, j.landing, j.absorbed) * (1.0 - ramp(frame, j.absorbed, j.recovered)));
      // Arms swing back in the crouch, forward and up through the take-off, down on landing.
      arm_back += deg(45) * ramp(frame, j.start, j.crouched) -
                  deg(185) * ramp(frame, j.crouched, j.takeoff + flight / 2) +
                  deg(140) * ramp(frame, j.takeoff + flight / 2, j.recovered);
      toe_point += deg(35) * window(frame, j.crouched, j.takeoff, j.landing - 2, j.landing);
      airborne += window(frame, j.takeoff - 1.5, j.takeoff + 0.5, j.landing - 0.5, j.landing + 1.5);
      const double v = (frame - j.takeoff) / flight;
      if (v > 0.0 && v < 1.0) {
        pose.lift += j.height * 4.0 * v * (1.0 - v);
        pose.drift.y() += j.distance / flight;
        tuck += bump(v);
      }
    }
    crouch(pose, bend, deg(55), deg(85), deg(25) * bend);
    for (const Limbs& leg : {kLeft, kRight}) {
      pose.bone[leg.shin] = rot_x(deg(20) * tuck) * pose.bone[leg.shin];
      level_foot(pose, leg, toe_point);
    }
    for (const Limbs& arm : {kLeft, kRight}) {
      pose.bone[arm.upper_arm] = rot_x(arm_back);
      pose.bone[arm.forearm] = rot_x(-deg(15));
    }
    pose.support = 1.0 - std::min(1.0, airborne);
    add_breathing(pose, frame, breath_phase);
    return pose;
  });
}

Motion sample_kick(Random& random, DurationRange range, const Limbs& leg) {
  const Limbs& standing = leg.side > 0 ? kRight : kLeft;
  // Chamber (knee up), snap the shin out, hold, pull it back, put the foot down.
  struct Kick {
    double start, chambered, extended, held, retracted, lowered;
  };
  const int count = random.chance(0.7) ? 1 : 2;
  std::vector<Kick> kicks;
  double time = random.uniform(4, 12);
  for (int i = 0; i < count; ++i) {
    if (i > 0) time += random.uniform(4, 10);
    Kick k;
    k.start = time;
    k.chambered = k.start + random.uniform(6, 9);
    k.extended = k.chambered + random.uniform(4, 6);
    k.held = k.extended + random.uniform(1, 4);
    k.retracted = k.held + random.uniform(4, 7);
    k.lowered = k.retracted + random.uniform(5, 8);
    kicks.push_back(k);
    time = k.lowered;
  }
  const double natural = time + random.uniform(5, 12);
  const double hip_peak = deg(random.uniform(60, 95));
  const double knee_chambered = deg(random.uniform(70, 95));
  const double knee_extended = deg(random.uniform(5, 15));
  const double lean_back = deg(random.uniform(5, 10));
  const double arms_out = deg(random.uniform(15, 30));
  const double breath_phase = random.uniform();
  return fit_timeline(natural, range, [=](double frame) {
    BodyPose pose;
    double raised = 0, extension = 0;
    for (const Kick& k : kicks) {
      raised += window(frame, k.start, k.chambered, k.retracted, k.lowered);
      extension += window(frame, k.chambered, k.extended, k.held, k.retracted);
    }
    pose.bone[leg.thigh] = rot_x(-hip_peak * (0.7 * raised + 0.3 * extension));
    pose.bone[leg.shin] = rot_x(raised * (knee_chambered + extension * (knee_extended - knee_chambered)));
    pose.bone[leg.foot] = rot_x(deg(25) * raised);  // toes pointed along the shin
    // The standing leg softens and takes the pelvis over its foot.
    pose.bone[standing.thigh] = rot_z(leg.side * deg(4) * raised) * rot_x(-deg(6) * raised);
    pose.bone[standing.shin] = rot_x(deg(10) * raised);
    level_foot(pose, standing);
    pose.bone[bone::kLowerSpine] = rot_x(-lean_back * raised / 2);
    pose.bone[bone::kMiddleSpine] = rot_x(-lean_back * raised / 2);
    for (const Limbs& arm : {kLeft, kRight}) {  // arms out for balance
      pose.bone[arm.upper_arm] = rot_z(arm.side * arms_out * raised);
      pose.bone[arm.forearm] = rot_x(-deg(10) - deg(40) * raised);
    }
    add_breathing(pose, frame, breath_phase);
    return pose;
  });
}

Motion sample_squat(Random& random, DurationRange range) {
  struct Rep {
    double start, down, hold, up;
  };
  const int count = random.integer(1, 3);
  std::vector<Rep> reps;
  double time = random.uniform(3, 10);
  for (int i = 0; i < count; ++i) {
    if (i > 0) time += random.uniform(2, 8);
    Rep r{time, random.uniform(12, 20), random.uniform(2, 8), random.uniform(12, 20)};
    reps.push_back(r);
    time += r.down + r.hold + r.up;
  }
  const double natural = time + random.uniform(3, 10);
  const double depth = random.uniform(0.6, 1.0);
  const double lean = deg(random.uniform(25, 40));
  const double arms_forward = deg(random.uniform(20, 90));
  const double width = deg(random.uniform(4, 8));
  const double breath_phase = random.uniform();
  return fit_timeline(natural, range, [=](double frame) {
    BodyPose pose;
    double down = 0;
    for (const Rep& r : reps) down += window(frame, r.start, r.start + r.down, r.start + r.down + r.hold,
                                             r.start + r.down + r.hold + r.up);
    crouch(pose, down * depth, deg(95), deg(115), lean * down * depth, width);
    level_foot(pose, kLeft);
    level_foot(pose, kRight);
    for (const Limbs& arm : {kLeft, kRight}) {  // arms reach forward for balance
      pose.bone[arm.upper_arm] = rot_x(-arms_forward * down);
      pose.bone[arm.forearm] = rot_x(-deg(10));
    }
    add_breathing(pose, frame, breath_phase);
    return pose;
  });
}

Motion sample_sit_down_stand_up(Random& random, DurationRange range) {
  const double lead_in = random.uniform(2, 10);
  const double sitting_down = random.uniform(20, 30);
  const double seated = random.uniform(20, 60);
  const double getting_up = random.uniform(18, 28);
  const double natural = lead_in + sitting_down + seated + getting_up + random.uniform(4, 12);
  // Thighs level and shins vertical: seated on a chair-height support.
  const double hip = deg(random.uniform(85, 95));
  const double knee = deg(random.uniform(85, 95));
  const double seated_lean = deg(random.uniform(0, 10));
  const double upper_arm = deg(random.uniform(25, 40));
  const double forearm = deg(random.uniform(40, 60));
  const double breath_phase = random.uniform();
  const double up_start = lead_in + sitting_down + seated;
  return fit_timeline(natural, range, [=](double frame) {
    BodyPose pose;
    const double sit = window(frame, lead_in, lead_in + sitting_down, up_start, up_start + getting_up);
    // The trunk pitches forward while the weight moves between feet and seat.
    const double shift = bump((frame - lead_in) / sitting_down) + bump((frame - up_start) / getting_up);
    crouch(pose, sit, hip, knee, seated_lean * sit + deg(30) * shift);
    level_foot(pose, kLeft);
    level_foot(pose, kRight);
    for (const Limbs& arm : {kLeft, kRight}) {  // hands come to rest on the thighs
      pose.bone[arm.upper_arm] = rot_x(-upper_arm * sit);
      pose.bone[arm.forearm] = rot_x(-deg(10) - forearm * sit);
    }
    add_breathing(pose, frame, breath_phase);
    return pose;
  });
}

}  // namespace ms::synth::detail
