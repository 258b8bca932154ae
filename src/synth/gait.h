// Cyclic stepping shared by every family that moves its feet: walking, running,
// side steps, stepping round in a turn or a spin. One gait cycle is two steps; the
// left leg starts its stance at phase 0, the right leg half a cycle later.
#pragma once
#include "src/synth/body_pose.h"
#include "src/synth/pose_math.h"

namespace ms::synth {

struct GaitStyle {
  double travel_direction = 0.0;  // body frame, rad: 0 forward, pi backward, +pi/2 left
  double leg_swing = 0.0;         // rad either side of vertical along the travel direction
  double stance_fraction = 0.6;   // of the cycle; >= 0.5 so a foot is always planted
  double knee_stance = 0.0;       // rad, knee bend while the foot is planted
  double knee_swing = 0.0;        // rad, extra knee bend at mid-swing
  double swing_hip_lift = 0.0;    // rad, extra hip flexion at mid-swing (stepping in place)
  double stance_width = deg(2);   // rad, both hips abducted outward
  double arm_swing = 0.0;         // rad, arm swing opposite the legs (sagittal travel only)
  double elbow_flex = deg(10);    // rad
  double trunk_lean = 0.0;        // rad forward
  double pelvis_twist = 0.0;      // rad, pelvis yaw toward the forward leg
  double bounce = 0.0;            // m, root lift between foot strikes (running)
};

// Writes the legs, arms, trunk and lift of `pose` for gait phase `phase` (cycles).
// `weight` in [0, 1] scales the whole gait, so 0 is the standing pose: families fade
// stepping in and out with it.
void apply_gait(const GaitStyle& style, double phase, double weight, BodyPose& pose);

}  // namespace ms::synth
