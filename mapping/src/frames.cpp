#include "strata/mapping/frames.h"

namespace strata::mapping {

const Eigen::Matrix3d& R_enu_ned() {
  static const Eigen::Matrix3d r = (Eigen::Matrix3d() << 0, 1, 0,  //
                                    1, 0, 0,                       //
                                    0, 0, -1)
                                       .finished();
  return r;
}

Eigen::Vector3d NedToEnu(const Eigen::Vector3d& v_ned) { return R_enu_ned() * v_ned; }

Eigen::Vector3d EnuToNed(const Eigen::Vector3d& v_enu) { return R_enu_ned().transpose() * v_enu; }

Eigen::Quaterniond NedToEnu(const Eigen::Quaterniond& q_ned_body) {
  return Eigen::Quaterniond(R_enu_ned() * q_ned_body.toRotationMatrix()).normalized();
}

Eigen::Quaterniond EnuToNed(const Eigen::Quaterniond& q_map_body) {
  return Eigen::Quaterniond(R_enu_ned().transpose() * q_map_body.toRotationMatrix()).normalized();
}

Eigen::Quaterniond QuatFromRollPitchYaw(double roll_rad, double pitch_rad, double yaw_rad) {
  return (Eigen::AngleAxisd(yaw_rad, Eigen::Vector3d::UnitZ()) *
          Eigen::AngleAxisd(pitch_rad, Eigen::Vector3d::UnitY()) *
          Eigen::AngleAxisd(roll_rad, Eigen::Vector3d::UnitX()))
      .normalized();
}

}  // namespace strata::mapping
