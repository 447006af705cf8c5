/// @file vehicle.h
/// @brief Sensor mounting (extrinsics) of the simulated vehicles: true and as believed.
#pragma once

#include <Eigen/Geometry>
#include <map>
#include <string>

namespace strata::sim {

/// Pose of a sensor in the body frame (FRD): p_body = q_body_sensor * p_sensor + t_body_sensor.
struct Mount {
  Eigen::Vector3d t_body_sensor_m = Eigen::Vector3d::Zero();
  Eigen::Quaterniond q_body_sensor = Eigen::Quaterniond::Identity();
};

/// Sensor id (= log record source) -> mount.
using Mounts = std::map<std::string, Mount>;

/// True mounts of the vehicle type ("asv" or "hrov").
Mounts TrueMounts(const std::string& vehicle);

/// What the vehicle believes: the truth, with the multibeam rotated by `misalign_deg`
/// (about the fixed axis (1, 0.5, 0.25) normalized) and shifted by `misalign_m` (along
/// (1, -1, 0.5) normalized). Zero errors = the truth.
Mounts BelievedMounts(const Mounts& truth, double misalign_deg, double misalign_m);

}  // namespace strata::sim
