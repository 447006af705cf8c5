/// @file pose_trajectory.h
/// @brief Timed poses T_map_body (the TUM trajectory contract of DESIGN.md section 2),
/// interpolated on SE(3).
#pragma once

#include <Eigen/Geometry>
#include <optional>
#include <string>
#include <vector>

#include "strata/result.h"

namespace strata::ingest {

/// A rigid pose: body origin in map ENU and the rotation body (FRD) -> map.
struct Pose {
  Eigen::Vector3d p_map = Eigen::Vector3d::Zero();
  Eigen::Quaterniond q_map_body = Eigen::Quaterniond::Identity();
};

/// One line of a TUM trajectory file, `t x y z qx qy qz qw` and a newline (6 decimals for
/// the time and position, 9 for the quaternion), whole whatever the numbers: what ReadTum
/// reads, and what every writer of poses writes.
std::string TumLine(double t, const Eigen::Vector3d& p, const Eigen::Quaterniond& q);

/// The pose-source seam: the body pose T_map_body at a time, or none there. A given
/// trajectory (TUM), the log's own pose records, the localizer's fused navigation and a
/// registration's corrections of one of those are pose sources; a camera's visual odometry
/// or a vendor's fused INS solution will be.
class PoseSource {
 public:
  virtual ~PoseSource() = default;
  /// The pose at `t_s`; nullopt where the source has none (outside it, across a gap).
  virtual std::optional<Pose> PoseAt(double t_s) const = 0;
};

/// Poses sorted by time. Immutable after construction; thread-safe.
class PoseTrajectory final : public PoseSource {
 public:
  /// `t_s` strictly increasing, same size as `poses`. @throw std::invalid_argument otherwise.
  PoseTrajectory(std::vector<double> t_s, std::vector<Pose> poses);
  PoseTrajectory() = default;

  /// Reads `t x y z qx qy qz qw` lines ('#' comments allowed). Errors name the line:
  /// kIo, kInvalidArgument (bad number, non-unit quaternion, time not increasing).
  static Result<PoseTrajectory> ReadTum(const std::string& path);

  /// The pose at `t_s`: linear in position, slerp in rotation between the neighbouring
  /// samples. nullopt outside [front, back] or across a gap longer than `max_gap_s`.
  std::optional<Pose> At(double t_s, double max_gap_s = 1.0) const;
  /// At(t_s) with the default gap: a scan has no pose across a gap over 1 s.
  std::optional<Pose> PoseAt(double t_s) const override { return At(t_s); }

  size_t size() const { return t_.size(); }
  double front_time() const { return t_.front(); }
  double back_time() const { return t_.back(); }
  const std::vector<double>& times() const { return t_; }
  const std::vector<Pose>& poses() const { return poses_; }

 private:
  std::vector<double> t_;
  std::vector<Pose> poses_;
};

}  // namespace strata::ingest
