// The action families of the synthetic dataset. Each is a procedural motion with
// randomised speed, amplitude, direction, timing and duration, different enough from
// the others that an evaluator can tell them apart by the motion alone.
#pragma once
#include <functional>
#include <string>
#include <vector>

#include "src/synth/body_pose.h"
#include "src/synth/random.h"

namespace ms::synth {

enum class Family {
  walk_forward,
  walk_backward,
  run,
  jump,
  turn_left,
  turn_right,
  wave_right_hand,
  wave_left_hand,
  raise_both_arms,
  kick_left,
  kick_right,
  squat,
  sit_down_stand_up,
  spin,
  stand_idle,
  side_step_left,
  side_step_right,
};

struct FamilyInfo {
  Family family;
  std::string name;             // snake_case, as written to synth.json
  std::string action_category;  // BABEL act_cat
};

// Every family, in enum order.
const std::vector<FamilyInfo>& families();
const FamilyInfo& info(Family family);

// One randomised instance of a family: `frames` poses long, but `pose` answers for
// any time (frames, fractional allowed). Before 0 and after the end a motion holds
// its first/last pose, or, for cyclic ones, keeps going, so a composition can blend
// across segment boundaries.
struct Motion {
  int frames = 0;
  std::function<BodyPose(double frame)> pose;
};

// A random instance lasting between min_frames and max_frames (inclusive).
Motion sample_motion(Family family, Random& random, int min_frames, int max_frames);

}  // namespace ms::synth
