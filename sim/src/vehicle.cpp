#include "strata/sim/vehicle.h"

#include <cmath>

namespace strata::sim {
namespace {

Mount At(double x, double y, double z, double yaw_deg = 0, double pitch_deg = 0) {
  Mount m;
  m.t_body_sensor_m = Eigen::Vector3d(x, y, z);
  m.q_body_sensor = Eigen::AngleAxisd(yaw_deg * M_PI / 180, Eigen::Vector3d::UnitZ()) *
                    Eigen::AngleAxisd(pitch_deg * M_PI / 180, Eigen::Vector3d::UnitY());
  return m;
}

}  // namespace

Mounts TrueMounts(const std::string& vehicle) {
  Mounts m;
  m["imu"] = At(0, 0, 0);  // the IMU defines the body frame
  if (vehicle == "hrov") {
    m["mbes"] = At(0.6, 0.0, 0.35);
    m["dvl"] = At(-0.3, 0.0, 0.4, 45.0);  // rotated 45 deg about z, as DVLs often are
    m["usbl"] = At(0.0, 0.0, -0.5);       // transponder on top
    m["pressure"] = At(-0.4, 0.1, 0.0);
  } else {
    m["mbes"] = At(0.4, 0.0, 0.5);   // below the hull
    m["gnss"] = At(0.0, 0.0, -1.2);  // primary antenna on the mast
  }
  return m;
}

Mounts BelievedMounts(const Mounts& truth, double misalign_deg, double misalign_m) {
  Mounts m = truth;
  if (auto it = m.find("mbes"); it != m.end()) {
    const Eigen::Vector3d axis = Eigen::Vector3d(1, 0.5, 0.25).normalized();
    it->second.q_body_sensor =
        Eigen::Quaterniond(Eigen::AngleAxisd(misalign_deg * M_PI / 180, axis)) *
        it->second.q_body_sensor;
    it->second.t_body_sensor_m += misalign_m * Eigen::Vector3d(1, -1, 0.5).normalized();
  }
  return m;
}

}  // namespace strata::sim
