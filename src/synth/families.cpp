#include "src/synth/families.h"

#include <cmath>
#include <stdexcept>

#include "src/synth/family_motions.h"

namespace ms::synth {

const std::vector<FamilyInfo>& families() {
  static const std::vector<FamilyInfo> kFamilies = {
      {Family::walk_forward, "walk_forward", "walk"},
      {Family::walk_backward, "walk_backward", "backwards movement"},
      {Family::run, "run", "run"},
      {Family::jump, "jump", "jump"},
      {Family::turn_left, "turn_left", "turn"},
      {Family::turn_right, "turn_right", "turn"},
      {Family::wave_right_hand, "wave_right_hand", "wave"},
      {Family::wave_left_hand, "wave_left_hand", "wave"},
      {Family::raise_both_arms, "raise_both_arms", "raising body part"},
      {Family::kick_left, "kick_left", "kick"},
      {Family::kick_right, "kick_right", "kick"},
      {Family::squat, "squat", "squat"},
      {Family::sit_down_stand_up, "sit_down_stand_up", "sit"},
      {Family::spin, "spin", "turn"},
      {Family::stand_idle, "stand_idle", "stand"},
      {Family::side_step_left, "side_step_left", "side to side movement"},
      {Family::side_step_right, "side_step_right", "side to side movement"},
  };
  return kFamilies;
}

const FamilyInfo& info(Family family) { return families().at(static_cast<size_t>(family)); }

Motion sample_motion(Family family, Random& random, int min_frames, int max_frames) {
  if (min_frames < 2 || max_frames < min_frames)
    throw std::invalid_argument("sample_motion: bad duration range " + std::to_string(min_frames) + ".." +
                                std::to_string(max_frames));
  const detail::DurationRange range{min_frames, max_frames};
  using namespace detail;
  switch (family) {
    case Family::walk_forward: return sample_walk(random, range, /*backward=*/false);
    case Family::walk_backward: return sample_walk(random, range, /*backward=*/true);
    case Family::run: return sample_run(random, range);
    case Family::jump: return sample_jump(random, range);
    case Family::turn_left: return sample_turn(random, range, +1.0);
    case Family::turn_right: return sample_turn(random, range, -1.0);
    case Family::wave_right_hand: return sample_wave(random, range, kRight);
    case Family::wave_left_hand: return sample_wave(random, range, kLeft);
    case Family::raise_both_arms: return sample_raise_both_arms(random, range);
    case Family::kick_left: return sample_kick(random, range, kLeft);
    case Family::kick_right: return sample_kick(random, range, kRight);
    case Family::squat: return sample_squat(random, range);
    case Family::sit_down_stand_up: return sample_sit_down_stand_up(random, range);
    case Family::spin: return sample_spin(random, range);
    case Family::stand_idle: return sample_stand_idle(random, range);
    case Family::side_step_left: return sample_side_step(random, range, kLeft);
    case Family::side_step_right: return sample_side_step(random, range, kRight);
  }
  throw std::invalid_argument("sample_motion: unknown family");
}

namespace detail {

Motion fit_timeline(double natural_frames, DurationRange range, std::function<BodyPose(double)> pose) {
  Motion motion;
  motion.frames = std::clamp(static_cast<int>(std::lround(natural_frames)), range.min_frames, range.max_frames);
  if (natural_frames > range.max_frames) {
    const double speed = natural_frames / range.max_frames;
    motion.pose = [pose, speed](double frame) {
      BodyPose p = pose(frame * speed);
      p.turn *= speed;  // per-frame rates: a faster playback covers the same angle
      p.drift *= speed;
      return p;
    };
  } else {
    const double lead = (motion.frames - natural_frames) / 2.0;
    motion.pose = [pose, lead](double frame) { return pose(frame - lead); };
  }
  return motion;
}

void add_breathing(BodyPose& pose, double frame, double phase) {
  // About 15 breaths a minute.
  const double breath = std::sin(2.0 * kPi * (frame / 80.0 + phase));
  pose.bone[bone::kMiddleSpine] = rot_x(deg(1.2) * breath) * pose.bone[bone::kMiddleSpine];
  pose.bone[bone::kNeck] = rot_x(-deg(0.8) * breath) * pose.bone[bone::kNeck];
}

void relax_arms(BodyPose& pose, double elbow_flex) {
  for (const Limbs& arm : {kLeft, kRight}) {
    pose.bone[arm.upper_arm] = Eigen::Quaterniond::Identity();
    pose.bone[arm.forearm] = rot_x(-elbow_flex);
  }
}

}  // namespace detail
}  // namespace ms::synth
