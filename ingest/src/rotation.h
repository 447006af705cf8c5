/// @file rotation.h
/// @brief Rotation vectors and quaternions (internal to ingest): the exponential and
/// logarithm maps and the cross-product matrix, shared by the localizer's filter, SLAM,
/// registration and scan preparation.
#pragma once

#include <Eigen/Core>
#include <Eigen/Geometry>
#include <cmath>

namespace strata::ingest::rotation {

/// [v]x: the matrix of the cross product v x.
inline Eigen::Matrix3d Skew(const Eigen::Vector3d& v) {
  Eigen::Matrix3d m;
  m << 0, -v.z(), v.y(), v.z(), 0, -v.x(), -v.y(), v.x(), 0;
  return m;
}

/// The rotation of the rotation vector th (angle |th| about th / |th|).
inline Eigen::Quaterniond ExpQ(const Eigen::Vector3d& th) {
  const double a = th.norm();
  if (a < 1e-12)
    return Eigen::Quaterniond(1, 0.5 * th.x(), 0.5 * th.y(), 0.5 * th.z()).normalized();
  return Eigen::Quaterniond(Eigen::AngleAxisd(a, th / a));
}

/// The rotation vector of q (the inverse of ExpQ, angle in [0, pi]).
inline Eigen::Vector3d LogQ(Eigen::Quaterniond q) {
  if (q.w() < 0) q.coeffs() = -q.coeffs();
  const Eigen::Vector3d v = q.vec();
  const double s = v.norm();
  if (s < 1e-12) return 2 * v;
  return 2 * std::atan2(s, q.w()) * v / s;
}

}  // namespace strata::ingest::rotation
