/// @file localizer.h
/// @brief Navigation fusion: a vehicle log's IMU, DVL, USBL, pressure and GNSS records
/// into body poses with covariance (DESIGN.md section 5).
///
/// Design: a 15-state error-state Kalman filter (ESKF; Sola, "Quaternion kinematics for
/// the error-state Kalman filter", 2017) over [dp_ned, dv_ned, dtheta_body, d_accel_bias,
/// d_gyro_bias], with the attitude as a quaternion in the nominal state. The AHRS is the
/// filter's attitude half: static alignment (roll and pitch from the mean specific force,
/// heading from GNSS dual-antenna heading or the tilt-compensated magnetometer with
/// hard-iron correction and declination), then gyro integration corrected by every aid.
/// The seed design (a separate AHRS feeding a 9-state [p, v, accel bias] filter) cannot
/// let USBL fixes or DVL velocity correct heading, and its position covariance ignores
/// attitude error; here attitude and gyro bias are states, so a heading error that makes
/// DVL dead reckoning diverge from the USBL fixes is corrected, and the pose covariance
/// has its attitude block (1 deg of roll moves a sounding 0.7 m at 40 m range).
///
/// Every update passes a chi-square gate on its Mahalanobis distance (per-sensor
/// probability); accepted and rejected counts, innovation statistics and gaps are
/// reported per sensor. Offline, a Rauch-Tung-Striebel smoother runs backward over the
/// filter's nodes (one per update time, at least every `node_interval_s`).
///
/// Records out of time order (instruments logging through separate buffers) are sorted
/// in before filtering: offline the whole log is in memory (a few hundred bytes per
/// navigation record; scans are skipped), so any delay is handled, and counted.
///
/// Simplifications, stated: Earth rotation (15 deg/h) and Coriolis are not modelled (the
/// simulator's IMU does not sense them either); USBL and DVL acoustic compensation scales
/// ranges and velocities by the ratio of the profile's sound speed to the instrument's,
/// without ray bending.
#pragma once

#include <Eigen/Core>
#include <Eigen/Geometry>
#include <functional>
#include <map>
#include <string>
#include <vector>

#include "strata/ingest/pose_trajectory.h"
#include "strata/result.h"

namespace strata::ingest {

/// Filter settings. Units in names; sigmas are 1-sigma. Zero / NaN mean "from the log".
struct LocalizerOptions {
  // Environment.
  double gravity_mps2 = 0;  ///< 0 = header metadata "gravity_mps2", else WGS84 normal gravity
  double water_density_kgpm3 = 0;  ///< 0 = header metadata "water_density_kgpm3", else 1000
  double atmosphere_pa = 101325;   ///< air pressure at the water surface
  double declination_deg = NAN;    ///< NaN = header metadata "magnetic_declination_deg"
  // Initialization: the vehicle holds still (in position) for the first align_s.
  double align_s = 10;
  // IMU noise (tactical MEMS defaults): white noise densities and bias random walks.
  double gyro_arw_rad_per_sqrt_s = 5e-5;
  double accel_vrw_mps_per_sqrt_s = 3e-4;
  double gyro_bias_rw_radps_per_sqrt_s = 1e-6;
  double accel_bias_rw_mps2_per_sqrt_s = 5e-6;
  double gyro_bias_sigma0_radps = 1.5e-4;  ///< initial uncertainty (turn-on bias)
  double accel_bias_sigma0_mps2 = 1e-2;
  // Aids. Sigma floors apply on top of the records' own covariances.
  double mag_sigma_rad = 0.05;  ///< magnetometer heading, per sample (hard iron residue)
  double mag_rate_hz = 5;       ///< magnetometer updates are decimated to this rate
  double usbl_sigma_floor_m = 0.05;
  double dvl_sigma_floor_mps = 0.002;
  double pressure_sigma_pa = 0;  ///< 0 = 300 Pa
  double zupt_sigma_mps = 0.05;  ///< zero-velocity updates during alignment
  // Chi-square gate probability per update (dof from the measurement).
  double gate_probability = 0.99;
  std::map<std::string, double> gate_probability_by_source;  ///< overrides, by record source
  // Smoother and output.
  bool smooth = true;
  double node_interval_s = 0.1;  ///< smoother node spacing when no update arrives
  bool skip_corrupt = false;     ///< resynchronize past corrupt records (LogReader)
  /// False with a reason naming the field for a value out of range (LocalizeLog's check).
  bool IsValid(std::string* why) const;
};

/// Per-sensor statistics of one run.
struct SensorReport {
  uint64_t records = 0;            ///< records of this source seen
  uint64_t accepted = 0;           ///< updates that passed the gate
  uint64_t rejected = 0;           ///< updates the gate refused
  uint64_t unusable = 0;           ///< invalid / no bottom lock / before initialization
  double nis_mean = 0;             ///< mean normalized innovation squared of accepted updates
  int dof = 0;                     ///< measurement dimension (the expected NIS mean)
  Eigen::VectorXd innovation_rms;  ///< per component, accepted updates
  /// Intervals longer than 5x the median spacing (and > 2 s) without an accepted update.
  std::vector<std::pair<double, double>> gaps;
};

/// One output pose: T_map_body and its 6x6 covariance in the map frame, order
/// [x y z rx ry rz] (position in map ENU, m^2; rotation as a map-frame rotation vector,
/// R = Exp(phi) R_est, rad^2).
struct PoseWithCov {
  double t = 0;
  Pose pose;
  Eigen::Matrix<double, 6, 6> cov = Eigen::Matrix<double, 6, 6>::Zero();
};

struct LocalizerReport {
  std::map<std::string, SensorReport> sensors;  ///< by record source
  uint64_t imu_samples = 0;
  uint64_t out_of_order = 0;  ///< records earlier than a record before them (sorted in)
  uint64_t imu_gaps = 0;      ///< IMU steps longer than 5x nominal (bridged with held data)
  double t0 = 0, t1 = 0;      ///< filtered span
  // Initialization.
  double init_roll_rad = 0, init_pitch_rad = 0, init_heading_rad = 0;
  std::string heading_source;  ///< "gnss", "magnetometer", "none"
  Eigen::Vector3d hard_iron_ut = Eigen::Vector3d::Zero();
  double declination_rad = 0;
  double gravity_mps2 = 0, water_density_kgpm3 = 0;
  // Final estimates.
  Eigen::Vector3d accel_bias_mps2 = Eigen::Vector3d::Zero();
  Eigen::Vector3d gyro_bias_radps = Eigen::Vector3d::Zero();
  bool smoothed = false;
  size_t nodes = 0;
  double seconds = 0;  ///< wall time of the filter (and smoother)
};

struct LocalizationResult {
  /// Smoothed (or filtered) poses at the filter's nodes, time increasing.
  std::vector<PoseWithCov> nodes;
  /// The raw position fixes (USBL, GNSS) after the filter started, as body-origin
  /// positions (lever arm taken off through the filter's attitude at the time), gated or
  /// not, with their covariance: what the fused trajectory is compared against.
  std::vector<PoseWithCov> fixes;
  /// Times of the scan records (multibeam, range scans) seen in the log.
  std::vector<double> scan_times;
  LocalizerReport report;

  /// Pose and covariance at `t_s`, interpolated between nodes (linear in position and
  /// covariance, slerp in rotation). False outside the nodes' span.
  bool At(double t_s, PoseWithCov& out) const;
  /// The poses as a trajectory (for ingest --poses).
  PoseTrajectory Trajectory() const;
};

/// Localizes a vehicle log. `progress` gets the fraction done. Errors: the log's (kIo,
/// kCorrupt, ...), kInvalidArgument when the log has no IMU records or no position aid,
/// naming the log.
Result<LocalizationResult> LocalizeLog(const std::string& log_path,
                                       const LocalizerOptions& options = {},
                                       const std::function<void(double)>& progress = nullptr);

/// Writes poses as TUM (`t x y z qx qy qz qw`, T_map_body) and, if `cov_path` is not
/// empty, the covariance sidecar (one JSON object {"t":..., "cov":[36 values]} per line).
Result<void> WritePosesTum(const std::vector<PoseWithCov>& poses, const std::string& tum_path,
                           const std::string& cov_path);

/// The report as JSON text (pretty-printed).
std::string ReportJson(const LocalizerReport& report);

}  // namespace strata::ingest
