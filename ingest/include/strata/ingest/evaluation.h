/// @file evaluation.h
/// @brief Trajectory evaluation: absolute and relative pose error (APE, RPE) as the evo
/// package computes them (github.com/MichaelGrupp/evo, evo_ape / evo_rpe).
///
/// Pipeline: read -> associate (nearest time within max_diff, evo sync.associate_trajectories)
/// -> align (Umeyama on matched positions: none, SE(3) or Sim(3)) -> per-pose error ->
/// statistics (rmse, mean, median, std, min, max, sse; std is the population std, as numpy).
#pragma once

#include <Eigen/Geometry>
#include <string>
#include <vector>

#include "strata/ingest/pose_trajectory.h"
#include "strata/result.h"

namespace strata::ingest {

/// Trajectory file formats: TUM (`t x y z qx qy qz qw`, DESIGN.md section 2) or KITTI (a
/// row-major 3x4 matrix [R|t] per line, no times).
enum class TrajectoryFormat { kTum, kKitti };

/// Poses to evaluate, T_map_body each, with a time per pose when the format has times.
struct EvalTrajectory {
  std::vector<double> t_s;  ///< UTC seconds, one per pose; empty for KITTI
  std::vector<Eigen::Isometry3d> T_map_body;
  bool has_times() const { return !t_s.empty(); }
};

/// The poses of a timed trajectory.
EvalTrajectory ToEvalTrajectory(const PoseTrajectory& trajectory);

/// Reads a KITTI pose file: 12 numbers per line ('#' comments and blank lines skipped).
/// Errors name the file and line: kIo, kInvalidArgument.
Result<EvalTrajectory> ReadKitti(const std::string& path);

/// Reads `path` in `format` (TUM through PoseTrajectory::ReadTum: times strictly increasing).
Result<EvalTrajectory> ReadEvalTrajectory(const std::string& path, TrajectoryFormat format);

/// Pose pairs of two trajectories that belong together; `T_ref[k]` goes with `T_est[k]`.
struct MatchedPoses {
  std::vector<double> t_s;  ///< the reference time of each pair; empty without times
  std::vector<Eigen::Isometry3d> T_ref, T_est;
  size_t size() const { return T_ref.size(); }
};

/// evo's sync.associate_trajectories: each pose of the trajectory with fewer poses (`est`
/// on a tie) is matched to the pose of the other with the nearest time (the earlier on a
/// tie) if that is within `max_diff_s`; unmatched poses are dropped, a pose of the longer
/// one may be matched twice. Without times (KITTI) poses are matched by index, and the
/// counts must agree. Errors (kInvalidArgument): no match, counts differ, times on one side
/// only.
Result<MatchedPoses> Associate(const EvalTrajectory& ref, const EvalTrajectory& est,
                               double max_diff_s = 0.01);

/// A similarity transform x -> scale * R * x + t.
struct Sim3 {
  double scale = 1.0;
  Eigen::Matrix3d R = Eigen::Matrix3d::Identity();
  Eigen::Vector3d t = Eigen::Vector3d::Zero();
  Eigen::Vector3d operator*(const Eigen::Vector3d& x) const { return scale * (R * x) + t; }
};

/// Umeyama (IEEE PAMI 1991, via Eigen::umeyama): the Sim(3) (scale 1 unless `with_scale`)
/// minimising sum ||dst_i - (s R src_i + t)||^2. Columns are points. Errors
/// (kInvalidArgument): different sizes, fewer than 3 points, or a covariance of rank < 2
/// (points on a line), where evo raises "Degenerate covariance rank".
Result<Sim3> Umeyama(const Eigen::Matrix3Xd& src, const Eigen::Matrix3Xd& dst, bool with_scale);

/// Which alignment of the estimate to the reference precedes the errors.
enum class Alignment { kNone, kSe3, kSim3 };

/// What an error compares, as evo's PoseRelation. E = P^-1 Q (APE; P estimate, Q reference).
enum class PoseRelation {
  kTranslation,       ///< |t_E|, metres (APE: |p_est - p_ref|); evo's default
  kRotation,          ///< |R_E - I| (Frobenius), unitless
  kRotationAngleDeg,  ///< the angle of R_E, degrees
  kRotationAngleRad,  ///< the angle of R_E, radians
  kFull,              ///< |E - I| (Frobenius of the 4x4), unitless
};

/// How RPE picks its pose pairs, as evo: every `delta` poses, or every `delta` metres of
/// the estimate's path.
enum class DeltaUnit { kFrames, kMetres };

/// Evaluation settings; every field has evo's default.
struct PoseErrorOptions {
  double max_diff_s = 0.01;  ///< association window
  Alignment align = Alignment::kNone;
  int n_to_align = -1;  ///< align on the first N matched poses; -1: all
  PoseRelation relation = PoseRelation::kTranslation;
  // RPE only:
  double delta = 1.0;  ///< pair spacing, in `delta_unit` (an integer for frames)
  DeltaUnit delta_unit = DeltaUnit::kFrames;
  bool all_pairs = false;      ///< every pose starts a pair, instead of consecutive pairs
  double rel_delta_tol = 0.1;  ///< all_pairs in metres: accept |path - delta| <= tol * delta
  /// False with a reason for a value out of range.
  bool IsValid(std::string* why) const;
};

/// Summary statistics of the per-pose errors, as evo's get_all_statistics.
struct ErrorStats {
  size_t n = 0;
  double rmse = 0, mean = 0, median = 0, std = 0, min = 0, max = 0, sse = 0;
};

/// Statistics of `errors` (std is the population std); all zero for no errors.
ErrorStats ComputeStats(std::vector<double> errors);

/// The error of one APE or RPE evaluation.
struct EvalResult {
  Sim3 alignment;              ///< applied to the estimate (identity for kNone)
  size_t matched = 0;          ///< associated pose pairs
  std::vector<double> errors;  ///< one per pose (APE) or pose pair (RPE), in the relation's unit
  ErrorStats stats;
};

/// The alignment of the estimate to the reference that `config` asks for: Umeyama on the
/// first `n_to_align` matched positions (est -> ref); identity for kNone.
Result<Sim3> ComputeAlignment(const MatchedPoses& matched, const PoseErrorOptions& config);

/// `T` moved by `a` as evo's trajectory.align does: scale the position, then [R t] * pose.
Eigen::Isometry3d ApplyAlignment(const Sim3& a, const Eigen::Isometry3d& T);

/// APE of matched poses (evo metrics.APE after trajectory.align).
Result<EvalResult> ComputeApe(const MatchedPoses& matched, const PoseErrorOptions& config);

/// RPE of matched poses (evo metrics.RPE): E = (Q_i^-1 Q_j)^-1 (P_i^-1 P_j) over pairs
/// (i, j) chosen on the estimate. Errors (kInvalidArgument): no pair for `delta`.
Result<EvalResult> ComputeRpe(const MatchedPoses& matched, const PoseErrorOptions& config);

/// The rotation angle of `R` in [0, pi], radians.
double RotationAngleRad(const Eigen::Matrix3d& R);

}  // namespace strata::ingest
