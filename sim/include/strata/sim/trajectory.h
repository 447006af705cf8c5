/// @file trajectory.h
/// @brief The true vehicle motion: a filleted waypoint path at constant speed, plus waves.
#pragma once

#include <Eigen/Geometry>
#include <string>
#include <vector>

namespace strata::sim {

/// The true body pose and its derivatives at one time. Map ENU, body FRD.
struct Kinematics {
  Eigen::Vector3d p_map;          ///< body origin, m
  Eigen::Quaterniond q_map_body;  ///< body -> map
  Eigen::Vector3d v_map;          ///< velocity, m/s
  Eigen::Vector3d a_map;          ///< acceleration, m/s^2
  Eigen::Vector3d omega_body;     ///< angular rate in the body frame, rad/s
};

/// Motion parameters (a flat struct with defaults).
struct MotionOptions {
  double speed_mps = 1.2;
  double turn_radius_m = 4.0;  ///< fillet radius at waypoints (limited by segment lengths)
  double surface_z_m = 0.0;    ///< water surface elevation in map ENU
  double depth_m = 0.0;        ///< body origin depth below the water surface
  double still_s = 20.0;       ///< initial still period (AHRS alignment)
  double ramp_s = 5.0;         ///< speed ramp after it
  double roll_amp_rad = 0.03, roll_period_s = 4.3;
  double pitch_amp_rad = 0.015, pitch_period_s = 5.7;
  double heave_amp_m = 0.05, heave_period_s = 6.1;
  double yaw_amp_rad = 0.01, yaw_period_s = 11.0;
  /// False with a reason naming the field for a value out of range (Trajectory's check).
  bool IsValid(std::string* why) const;
};

/// A horizontal path through waypoints with arcs at the corners, driven at constant
/// speed after a still period and a smooth ramp; roll, pitch, heave and yaw wobble are
/// sums of sines (waves). Deterministic, thread-safe after construction.
class Trajectory {
 public:
  /// `waypoints_xy`: ENU (x east, y north), at least two, consecutive points distinct.
  Trajectory(std::vector<Eigen::Vector2d> waypoints_xy, MotionOptions motion, double t0_s);

  double start_time() const { return t0_; }
  double end_time() const { return t0_ + duration_; }
  double path_length() const { return length_; }
  /// Time at which the path's arc length reaches `s_m`.
  double TimeAtArcLength(double s_m) const;

  /// Pose at time t. Before the start the vehicle holds its first waypoint and after the
  /// end its last; the waves go on.
  void Pose(double t, Eigen::Vector3d& p_map, Eigen::Quaterniond& q_map_body) const;
  /// Pose and derivatives (central differences of Pose, h = 1 ms).
  Kinematics At(double t) const;

 private:
  struct Segment {
    bool arc = false;
    Eigen::Vector2d start, dir;     // line: start point, unit direction (ENU)
    Eigen::Vector2d center;         // arc: centre
    double radius = 0, angle0 = 0;  // arc: radius, polar angle of the start about centre
    double sign = 1;                // arc: +1 counter-clockwise (left turn), -1 clockwise
    double s0 = 0, length = 0;      // arc length at the start, length
  };
  // Everything inside works in time since start (tau): absolute UTC seconds (~1.7e9)
  // carry only 2.4e-7 s of resolution, too coarse for finite differences.
  void PoseAtTau(double tau, Eigen::Vector3d& p_map, Eigen::Quaterniond& q_map_body) const;
  double ArcLengthAtTau(double tau) const;
  void PathAt(double s, Eigen::Vector2d& xy, double& heading_rad) const;

  std::vector<Segment> segments_;
  MotionOptions m_;
  double t0_ = 0, duration_ = 0, length_ = 0;
};

/// Boustrophedon lines along x over [x0, x1] x [y0, y1] with `spacing_m` between lines,
/// then `cross_lines` lines along y, as waypoints.
std::vector<Eigen::Vector2d> LawnmowerWaypoints(double x0, double x1, double y0, double y1,
                                                double spacing_m, int cross_lines,
                                                double turn_out_m);

}  // namespace strata::sim
