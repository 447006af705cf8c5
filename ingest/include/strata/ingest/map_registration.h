/// @file map_registration.h
/// @brief Scan-to-map registration during ingest (`strata ingest --register`): each short
/// window of pings is aligned to the store's TSDF surface before it is integrated; the
/// alignment corrects the window's poses and, through the filter below, those after it
/// (or, smoothed, those before it too).
///
/// Method:
/// - The correction c = [w v] (a rotation vector and a translation, map frame) is applied to
///   the localization's body pose: p -> p + v, R -> Exp(w) R; a sounding x of that pose
///   moves to x + w x (x - p) + v.
/// - c is the state of a small Kalman filter over the survey: it starts at zero with the
///   localization's own covariance (the correction can be as large as the localization's
///   error), and its covariance grows by `q_*` per second between windows. Once it would
///   exceed the localization's (the localization improved, or no window aligned for
///   long), the correction restarts from zero with the localization's covariance.
/// - A window (`window_pings` scans, prepared at the corrected poses) is aligned by
///   Gauss-Newton on the point-to-surface residuals r = sdf(x): the map's signed distance
///   and its gradient, trilinear over voxels that the map holds with weight >= `min_weight`
///   (all eight corners), with a Huber weight. Its information H / sigma^2 is combined with
///   the filter's prior P^-1, so a direction the surface does not constrain (a flat floor
///   sliding sideways) keeps the prior instead of sliding.
/// - Gate: the step's Mahalanobis distance under the prior, d^T P^-1 d, must be within
///   `gate_chi2` (6 degrees of freedom), and enough soundings must have found the surface;
///   otherwise the window is refused and keeps the correction it had.
/// - Smoothing (what `strata ingest --register` does unless --register-causal): the filter
///   records each window's prior and posterior (windows()), and SmoothCorrections runs the
///   Rauch-Tung-Striebel pass back over them, so that each window's correction uses the
///   windows after it too (a stretch that could not align gets its neighbours'); the
///   ingest then integrates at the smoothed corrections, linear between windows
///   (CorrectionTrack).
#pragma once

#include <Eigen/Core>
#include <functional>
#include <string>
#include <vector>

#include "strata/ingest/pose_trajectory.h"
#include "strata/ingest/scan_prep.h"
#include "strata/mapping/tsdf_volume.h"

namespace strata::ingest {

struct MapRegistrationOptions {
  size_t window_pings = 40;
  int iterations = 6;
  /// Voxels with less weight are not surface the map knows. 1 (seen once, at the default
  /// sensor weight) keeps this log's own scans of the passes before, seen once by the
  /// time a window comes to them, and most of what a window overlaps. On hrov, 3 left
  /// them out: 0.025 m APE instead of 0.019 (BENCHMARKS.md).
  float min_weight = 1.0f;
  double max_abs_sdf_m = 0.35;  ///< samples further from the surface are left out
  double huber_m = 0.05;        ///< Huber threshold of the residual
  double point_sigma_m = 0.15;  ///< of one residual (neighbours are correlated)
  size_t min_points = 200;      ///< soundings on the map's surface, per window
  double gate_chi2 = 22.46;     ///< 6 degrees of freedom, 99.9 %
  double q_pos_m = 0.005;       ///< random walk of the correction, m per sqrt(s)
  double q_rot_rad = 0.0002;    ///< rad per sqrt(s)
  /// False with a reason naming the field for a value out of range.
  bool IsValid(std::string* why) const;
};

struct MapRegistrationStats {
  uint64_t windows = 0;
  uint64_t accepted = 0;
  uint64_t refused_few_points = 0;  ///< too few soundings on the map's surface
  uint64_t refused_gate = 0;        ///< the step was beyond what the covariance allows
  uint64_t refused_solve = 0;       ///< the normal equations gave no finite step
  uint64_t bad_covariance = 0;      ///< windows whose localization covariance was not one
                                    ///< (NaN, a variance <= 0): the fallback was used
  uint64_t restarts = 0;  ///< corrections forgotten: the localization became the better estimate
  double max_correction_pos_m = 0;  ///< of the running correction
};

/// The filter around one window, as the smoother needs it: the prior (the correction after
/// the walk since the window before, or a restart) and the posterior (the prior again if
/// the window was refused). Vectors [w v], covariances in that order.
struct RegistrationWindow {
  double t_s = 0;  ///< the middle of the window (data time)
  Eigen::Matrix<double, 6, 1> c_prior, c_post;
  Eigen::Matrix<double, 6, 6> P_post;
  /// The prior's covariance by the walk from the window before (before the filter caps it
  /// at the localization's): the smoother's link.
  Eigen::Matrix<double, 6, 6> P_link;
  bool restarted = false;  ///< a correction was forgotten: no link to the window before
};

/// The corrections of all windows given all of them: a Rauch-Tung-Striebel pass backward
/// over the forward filter's windows (the walk between windows has F = I and covariance
/// P_link, and a restart cuts the chain). Returns one correction [w v] per window.
std::vector<Eigen::Matrix<double, 6, 1>> SmoothCorrections(
    const std::vector<RegistrationWindow>& windows);

/// A correction per time: linear between the windows' middles (sorted by time), held
/// before the first and after the last.
class CorrectionTrack {
 public:
  CorrectionTrack() = default;
  CorrectionTrack(std::vector<double> t_s, std::vector<Eigen::Matrix<double, 6, 1>> c);
  /// The pose at time t with the correction of t applied (as MapRegistrar::Corrected).
  Pose Corrected(const Pose& pose, double t) const;
  Eigen::Matrix<double, 6, 1> At(double t) const;
  size_t size() const { return t_.size(); }

 private:
  std::vector<double> t_;
  std::vector<Eigen::Matrix<double, 6, 1>> c_;
};

/// 6x6 covariance of the localization at a time, order [x y z rx ry rz] (PoseWithCov's).
using PoseCovAt = std::function<Eigen::Matrix<double, 6, 6>(double t_s)>;

class MapRegistrar {
 public:
  /// `fallback` (order [x y z rx ry rz]) replaces a covariance from `cov_at` that is not
  /// finite and positive.
  MapRegistrar(MapRegistrationOptions options, PoseCovAt cov_at,
               const Eigen::Matrix<double, 6, 6>& fallback);

  /// Continues from a saved state (an interrupted ingest resuming): the correction, its
  /// covariance and the time of the last window, as correction(), covariance(),
  /// last_time() gave them.
  void Restore(const Eigen::Matrix<double, 6, 1>& c, const Eigen::Matrix<double, 6, 6>& P,
               double t_last);
  double last_time() const { return t_last_; }

  /// The pose with the current correction applied.
  Pose Corrected(const Pose& pose) const;

  /// Aligns a window of scans (prepared at Corrected(poses[i])) to `map`, updates the
  /// correction, and moves the scans' points and origins and `poses` (the corrected ones,
  /// in and out) by the step.
  void Register(const mapping::TsdfVolume& map, std::vector<PreparedScan>& scans,
                std::vector<Pose>& poses);

  const MapRegistrationStats& stats() const { return stats_; }
  /// Every window seen so far, in order (for SmoothCorrections).
  const std::vector<RegistrationWindow>& windows() const { return windows_; }
  /// The running correction [w v] and its covariance.
  const Eigen::Matrix<double, 6, 1>& correction() const { return c_; }
  const Eigen::Matrix<double, 6, 6>& covariance() const { return P_; }

 private:
  MapRegistrationOptions o_;
  PoseCovAt cov_at_;
  Eigen::Matrix<double, 6, 6> fallback_;
  Eigen::Matrix<double, 6, 1> c_ = Eigen::Matrix<double, 6, 1>::Zero();  ///< [w v]
  Eigen::Matrix<double, 6, 6> P_ = Eigen::Matrix<double, 6, 6>::Zero();
  double t_last_ = 0;
  bool started_ = false;
  MapRegistrationStats stats_;
  std::vector<RegistrationWindow> windows_;
};

}  // namespace strata::ingest
