/// @file slam.h
/// @brief Drift correction of a survey trajectory by continuous-time semi-rigid SLAM
/// (Elseberg, Borrmann, Nuechter, Remote Sensing 5(11), 2013; `strata slam`).
///
/// Method:
/// 1. Nodes every `node_spacing_s` of the input trajectory. The unknowns are a small
///    correction xi_k = (w_k, v_k) in se(3) per node, applied in the map frame with the
///    rotation about the node's position c_k: x -> x + w_k x (x - c_k) + v_k. The correction
///    at a time between two nodes is the linear interpolation of theirs, so the trajectory
///    deforms smoothly (no rigid segments).
/// 2. Soundings: every scan prepared at the trajectory's pose (TimedPointsByPass), each
///    point with its scan time; per pass (SplitPasses) subsampled on a voxel grid.
/// 3. Correspondences: for every point of a pass, the nearest point of each later pass
///    within `max_corr_dist_m` (a hash grid per pass); the target's normal from its
///    neighbours.
///    Residual n . (p' - q'), both points moved by their own interpolated corrections:
///    linear in up to four node corrections; Huber-weighted, with the threshold and an
///    outlier gate from the robust scale of each pass pair's residuals.
/// 4. Priors: odometry xi_{k+1} - xi_k ~ 0 (sigma per node step), absolute xi_k ~ 0 with a
///    sigma per node (from `prior_sigmas`, e.g. the localizer's covariance sidecar, else
///    the defaults): it anchors the solution where GNSS was good and lets the surfaces move
///    it where GNSS was lost.
/// 5. Optionally (`estimate_boresight`) one more unknown, a small rotation d of the
///    scanning sensor's mounting in the body frame, common to all scans: a sounding x of a
///    scan from origin o at body attitude R moves by (R d) x (x - o).
/// 6. Sparse normal equations (SimplicialLDLT over 6K unknowns, 6(K+1) with the
///    boresight) solved, the correction
///    applied, the correspondences found again; `iterations` times or until the update is
///    tiny.
#pragma once

#include <Eigen/Core>
#include <string>
#include <vector>

#include "strata/ingest/consistency.h"
#include "strata/ingest/pose_trajectory.h"
#include "strata/result.h"

namespace strata::ingest {

/// Standard deviations of a trajectory at a time: [x y z] metres, [rx ry rz] radians.
struct PoseSigma {
  double t_s = 0;
  Eigen::Vector3d pos_m = Eigen::Vector3d::Constant(0.1);
  Eigen::Vector3d rot_rad = Eigen::Vector3d::Constant(0.0087);
};

struct SlamOptions {
  double node_spacing_s = 2.0;
  double voxel_m = 0.4;          ///< per-pass subsampling
  double max_corr_dist_m = 1.0;  ///< correspondence search radius
  int normal_neighbours = 10;
  /// Least Huber threshold of the point-to-plane residual; per pass pair it is
  /// max(huber_m, 1.345 x that pair's robust sigma).
  double huber_m = 0.05;
  /// Of one residual; above the sounding noise since neighbouring residuals are correlated.
  double point_sigma_m = 0.15;
  /// Residuals beyond this many robust sigmas (1.4826 x median |r| of their pass pair, or
  /// of all residuals for a pair with fewer than 200) are left out.
  double outlier_gate = 3.0;
  int iterations = 30;
  double min_update_m = 1e-3;  ///< stop when the largest node update moves less
  // Odometry prior: sigma of the change of the correction from one node to the next.
  double odo_sigma_pos_m = 0.02;
  double odo_sigma_rot_rad = 0.0005;
  /// Absolute prior where `prior_sigmas` is empty, and floors of the sigmas given there.
  PoseSigma default_sigma;
  double min_sigma_pos_m = 0.01;
  double min_sigma_rot_rad = 0.0002;
  /// Time-ordered; interpolated per node (nearest at the ends). Empty: default_sigma.
  std::vector<PoseSigma> prior_sigmas;
  ConsistencyOptions consistency;  ///< passes, scan preparation and the report metric
  bool evaluate_consistency = true;
  /// Also estimate one rotation of the scanning sensor's mounting for the whole survey
  /// (a boresight calibration, as a patch test gives): a mount error tilts opposite
  /// passes in opposite directions, and without this unknown the trajectory would be
  /// bent to make up for it. Prior: zero with this sigma per axis. Off here (the
  /// library's callers choose), on in `strata slam` unless --no-boresight.
  bool estimate_boresight = false;
  double boresight_sigma_rad = 0.035;
  /// False with a reason naming the field ("consistency: ..." for its own) if out of range.
  bool IsValid(std::string* why) const;
};

struct SlamIteration {
  uint64_t correspondences = 0;
  uint64_t outliers = 0;         ///< of them, left out
  double residual_rms_m = 0;     ///< of the point-to-plane residuals before the solve
  double residual_median_m = 0;  ///< of their absolute values
  double max_update_pos_m = 0, max_update_rot_rad = 0;
};

struct SlamReport {
  size_t nodes = 0, passes_used = 0;
  uint64_t points = 0, points_subsampled = 0;
  std::vector<SlamIteration> iterations;
  double max_correction_pos_m = 0, max_correction_rot_rad = 0;
  bool boresight_estimated = false;
  /// The mounting correction found (body frame rotation vector); the consistency after
  /// is evaluated with it (ScanPrepOptions::boresight_rad).
  Eigen::Vector3d boresight_rad = Eigen::Vector3d::Zero();
  bool consistency_evaluated = false;
  ConsistencyReport consistency_before, consistency_after;
  double seconds = 0;
};

struct SlamResult {
  PoseTrajectory trajectory;  ///< at the input's timestamps
  SlamReport report;
};

/// Reads the covariance sidecar of strata localize ({"t":..., "cov":[36 values]} a line,
/// 6x6 over [x y z rx ry rz]) as sigmas. Errors: kIo, kInvalidArgument naming the line.
Result<std::vector<PoseSigma>> ReadCovSigmas(const std::string& path);

/// The sigmas at time t, interpolated between the samples of `s` (sorted by time; the
/// first or last beyond them), `def` if there are none.
PoseSigma SigmaAt(const std::vector<PoseSigma>& s, double t, const PoseSigma& def);

/// Corrects `poses` against the soundings of the log at `log_path`. Errors: the log's,
/// kInvalidArgument for options out of range or a trajectory that does not cover the log's
/// scans, kNotFound when no two passes overlap.
Result<SlamResult> CorrectDrift(const std::string& log_path, const PoseTrajectory& poses,
                                const SlamOptions& options = {});

/// The report as JSON text.
std::string SlamReportJson(const SlamReport& report);

}  // namespace strata::ingest
