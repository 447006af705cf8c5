/// @file frames.h
/// @brief The one place where navigation NED meets map ENU (DESIGN.md section 2).
///
/// Navigation frame: NED (x north, y east, z down). Body frame: FRD (x forward,
/// y starboard, z down). Map frame: ENU (x east, y north, z up).
#pragma once

#include <Eigen/Geometry>

namespace strata::mapping {

/// Rotation taking NED vectors into ENU: (n, e, d) -> (e, n, -d). Its own inverse.
const Eigen::Matrix3d& R_enu_ned();

/// A position or vector in NED, expressed in ENU.
Eigen::Vector3d NedToEnu(const Eigen::Vector3d& v_ned);
/// A position or vector in ENU, expressed in NED.
Eigen::Vector3d EnuToNed(const Eigen::Vector3d& v_enu);

/// Attitude `q_ned_body` (body FRD -> NED) as `q_map_body` (body FRD -> map ENU).
Eigen::Quaterniond NedToEnu(const Eigen::Quaterniond& q_ned_body);
/// Attitude `q_map_body` (body FRD -> map ENU) as `q_ned_body`.
Eigen::Quaterniond EnuToNed(const Eigen::Quaterniond& q_map_body);

/// Body attitude in NED from roll, pitch, yaw (aerospace ZYX: yaw about down, then
/// pitch, then roll), radians; yaw 0 = north, positive clockwise seen from above.
Eigen::Quaterniond QuatFromRollPitchYaw(double roll_rad, double pitch_rad, double yaw_rad);

}  // namespace strata::mapping
