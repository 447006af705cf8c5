/// @file calibration.h
/// @brief Extrinsic calibration from two trajectories of the same run: the transform
/// between the two sensors' reference frames (trajectory alignment) and the mounting of
/// the target sensor on the reference body (hand-eye calibration AX = XB).
///
/// Model: T_target_i = M * T_ref_i * X, with M = T_targetmap_refmap (frame offset) and
/// X = T_refbody_targetbody (lever arm and mounting misalignment). The relative motions
/// A = T_ref_i^-1 T_ref_j and B = T_target_i^-1 T_target_j then satisfy A X = X B, free of M.
#pragma once

#include <Eigen/Geometry>
#include <string>
#include <vector>

#include "strata/ingest/evaluation.h"
#include "strata/result.h"

namespace strata::ingest {

/// The target's frame expressed in the reference's, fitted on positions.
struct FrameAlignment {
  Eigen::Isometry3d T_ref_target = Eigen::Isometry3d::Identity();  ///< x_ref = T * x_target
  size_t n = 0;                                                    ///< associated positions used
  double rms_before_m = 0;                                         ///< RMS of |x_ref - x_target|
  double rms_after_m = 0;  ///< RMS of |x_ref - T_ref_target x_target|
};

/// Umeyama without scale on associated positions: minimises sum |x_ref - R x_target - t|^2
/// (`matched.T_est` holds the target). With a known mounting `T_refbody_targetbody` (from
/// CalibrateHandEye) each target position is first moved to the reference body origin,
/// (T_target X^-1).translation(), which removes the lever arm from the fit; with identity
/// the fit is of the raw positions and absorbs the lever arm as an error up to its length.
/// Errors as Umeyama (collinear positions).
Result<FrameAlignment> AlignFrames(
    const MatchedPoses& matched,
    const Eigen::Isometry3d& T_refbody_targetbody = Eigen::Isometry3d::Identity());

/// Which relative motions feed the hand-eye calibration; every field has a default.
struct HandEyeOptions {
  double pair_dt_s = 1.0;  ///< each pose is paired with the first pose this much later
  size_t pair_step = 0;    ///< if > 0, pair poses this many apart instead (needed without times)
  double min_rotation_deg = 5.0;  ///< pairs whose reference motion rotates less are skipped
  /// False with a reason for a value out of range.
  bool IsValid(std::string* why) const;
};

/// X with the residuals of A_i X = X B_i, E_i = (A_i X)^-1 (X B_i), before (X = identity)
/// and after.
struct HandEyeResult {
  Eigen::Isometry3d T_refbody_targetbody = Eigen::Isometry3d::Identity();  ///< X
  size_t pairs = 0;                                                        ///< motion pairs used
  double rot_rms_before_deg = 0, rot_rms_after_deg = 0;
  double trans_rms_before_m = 0, trans_rms_after_m = 0;
};

/// Solves A_i X = X B_i: the rotation by Park & Martin (IEEE T-RA 1994): alpha_i =
/// log R_A_i = R_X beta_i, beta_i = log R_B_i, R_X from the SVD of sum beta_i alpha_i^T
/// (Kabsch); then the translation by linear least squares on
/// (R_A_i - I) t_X = R_X t_B_i - t_A_i. Errors (kInvalidArgument): sizes differ, fewer than
/// 2 pairs, rotation axes all parallel (X unobservable).
Result<Eigen::Isometry3d> SolveHandEye(const std::vector<Eigen::Isometry3d>& A,
                                       const std::vector<Eigen::Isometry3d>& B);

/// Hand-eye calibration of matched poses (`matched.T_est` holds the target): motion pairs
/// chosen by `config`, then SolveHandEye.
Result<HandEyeResult> CalibrateHandEye(const MatchedPoses& matched, const HandEyeOptions& config);

/// Roll, pitch, yaw (aerospace ZYX: R = Rz(yaw) Ry(pitch) Rx(roll)) of a rotation, radians.
Eigen::Vector3d RollPitchYawRad(const Eigen::Matrix3d& R);

}  // namespace strata::ingest
