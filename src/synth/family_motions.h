// Internal to families*.cpp: the per-family samplers and the helpers they share.
#pragma once
#include "src/synth/families.h"
#include "src/synth/gait.h"
#include "src/synth/pose_math.h"

namespace ms::synth::detail {

struct DurationRange {
  int min_frames, max_frames;
};

// A motion authored on its own natural timeline of `natural_frames` frames, fitted
// into the range: too long, it plays faster (rates scaled so distances and angles
// are kept); too short, it is padded with its first and last pose equally.
Motion fit_timeline(double natural_frames, DurationRange range, std::function<BodyPose(double)> pose);

// Gentle breathing in the chest, so that held poses are never frozen.
void add_breathing(BodyPose& pose, double frame, double phase);

// Arms hanging with the given elbow bend.
void relax_arms(BodyPose& pose, double elbow_flex);

// Locomotion (families_locomotion.cpp).
Motion sample_walk(Random& random, DurationRange range, bool backward);
Motion sample_run(Random& random, DurationRange range);
Motion sample_side_step(Random& random, DurationRange range, const Limbs& leading);
Motion sample_turn(Random& random, DurationRange range, double direction);  // +1 left
Motion sample_spin(Random& random, DurationRange range);

// Arm gestures and standing (families_gestures.cpp).
Motion sample_wave(Random& random, DurationRange range, const Limbs& arm);
Motion sample_raise_both_arms(Random& random, DurationRange range);
Motion sample_stand_idle(Random& random, DurationRange range);

// Whole-body leg actions (families_legs.cpp).
Motion sample_jump(Random& random, DurationRange range);
Motion sample_kick(Random& random, DurationRange range, const Limbs& leg);
Motion sample_squat(Random& random, DurationRange range);
Motion sample_sit_down_stand_up(Random& random, DurationRange range);

}  // namespace ms::synth::detail
