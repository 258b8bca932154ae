// Small shapes every procedural motion is built from: axis rotations in the body
// frame (X = the body's left, Y = up, Z = forward) and smooth time envelopes. All
// envelopes are C1 so joint angles never pop.
#pragma once
#include <Eigen/Geometry>
#include <algorithm>
#include <cmath>

namespace ms::synth {

constexpr double kPi = 3.14159265358979323846;

constexpr double deg(double degrees) { return degrees * kPi / 180.0; }

// Sign conventions of the body frame, used throughout the families:
//   rot_x(+a): a hanging limb swings backward, an upright bone leans forward
//              (hip flexion is rot_x(-a), knee flexion rot_x(+a), elbow flexion rot_x(-a)).
//   rot_y(+a): turns toward the body's left.
//   rot_z(+a): a hanging limb swings out to the body's left (left abduction; the right
//              side abducts with rot_z(-a)).
inline Eigen::Quaterniond rot_x(double a) { return Eigen::Quaterniond(Eigen::AngleAxisd(a, Eigen::Vector3d::UnitX())); }
inline Eigen::Quaterniond rot_y(double a) { return Eigen::Quaterniond(Eigen::AngleAxisd(a, Eigen::Vector3d::UnitY())); }
inline Eigen::Quaterniond rot_z(double a) { return Eigen::Quaterniond(Eigen::AngleAxisd(a, Eigen::Vector3d::UnitZ())); }

inline double clamp01(double x) { return std::clamp(x, 0.0, 1.0); }

// 0 before t0, 1 after t1, a smoothstep between (zero slope at both ends).
inline double ramp(double t, double t0, double t1) {
  if (t1 <= t0) return t < t0 ? 0.0 : 1.0;
  const double u = clamp01((t - t0) / (t1 - t0));
  return u * u * (3.0 - 2.0 * u);
}

// 0 before t0, 1 after t1, s^2 between: starts still and arrives at full speed (a
// push-off that hands its speed on to a flight).
inline double ease_in(double t, double t0, double t1) {
  const double u = t1 <= t0 ? (t < t0 ? 0.0 : 1.0) : clamp01((t - t0) / (t1 - t0));
  return u * u;
}

// 0 before t0, 1 after t1, 1 - (1 - s)^2 between: starts at full speed and arrives
// still (a landing that takes over the speed of a fall).
inline double ease_out(double t, double t0, double t1) { return 1.0 - ease_in(t1 + t0 - t, t0, t1); }

// Rises over [rise0, rise1], holds 1, falls over [fall0, fall1].
inline double window(double t, double rise0, double rise1, double fall0, double fall1) {
  return ramp(t, rise0, rise1) * (1.0 - ramp(t, fall0, fall1));
}

// sin^2(pi u) on [0, 1], 0 elsewhere: a bump with zero value and slope at its ends.
inline double bump(double u) {
  if (u <= 0.0 || u >= 1.0) return 0.0;
  const double s = std::sin(kPi * u);
  return s * s;
}

// Fractional part in [0, 1).
inline double wrap01(double x) { return x - std::floor(x); }

}  // namespace ms::synth
