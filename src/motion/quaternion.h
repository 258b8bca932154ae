// Quaternion formulas of HumanML3D's common/quaternion.py that Eigen does not spell
// the same way. Everything else (qmul, qrot, qinv on unit quaternions) is Eigen's
// operator*, q * v and conjugate().
#pragma once
#include <Eigen/Geometry>
#include <array>

namespace ms::motion {

// qbetween: the rotation taking direction `from` onto `to`, built as
// normalize(|from||to| + from.to, from x to). Unlike Eigen's FromTwoVectors it has no
// special case for opposite vectors (the result is NaN there, as in the original).
inline Eigen::Quaterniond rotation_between(const Eigen::Vector3d& from, const Eigen::Vector3d& to) {
  const Eigen::Vector3d axis = from.cross(to);
  Eigen::Quaterniond q(std::sqrt(from.squaredNorm() * to.squaredNorm()) + from.dot(to), axis.x(),
                       axis.y(), axis.z());
  q.coeffs() /= q.coeffs().norm();
  return q;
}

// quaternion_to_cont6d: the rotation matrix's first column, then its second column.
inline std::array<double, 6> to_cont6d(const Eigen::Quaterniond& q) {
  const Eigen::Matrix3d m = q.toRotationMatrix();
  return {m(0, 0), m(1, 0), m(2, 0), m(0, 1), m(1, 1), m(2, 1)};
}

}  // namespace ms::motion
