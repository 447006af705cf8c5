#include "strata/ingest/calibration.h"
#include "text_util.h"

#include <Eigen/SVD>
#include <algorithm>
#include <cmath>
#include <cstdio>
#include <string>

namespace strata::ingest {
namespace {

// Relative rotations beyond this are skipped: log R is ill-conditioned near pi.
constexpr double kMaxPairRotationDeg = 150.0;
// Second singular value of sum beta alpha^T below this fraction of the first: the rotation
// axes are (nearly) parallel, and the rotation about them is unobservable.
constexpr double kMinAxisSpread = 1e-3;
// Smallest singular value of the stacked (R_A - I) below this fraction of the largest: the
// lever arm along the common rotation axis is unobservable.
constexpr double kMinTranslationConditioning = 1e-6;

using detail::Invalid;
using detail::Num;

double AngleDeg(const Eigen::Matrix3d& R) { return RotationAngleRad(R) * 180.0 / M_PI; }

Eigen::Vector3d Log(const Eigen::Matrix3d& R) {
  const Eigen::AngleAxisd aa(R);
  return aa.angle() * aa.axis();
}

}  // namespace

Result<FrameAlignment> AlignFrames(const MatchedPoses& matched,
                                   const Eigen::Isometry3d& T_refbody_targetbody) {
  const size_t n = matched.size();
  const Eigen::Isometry3d X_inv = T_refbody_targetbody.inverse();
  Eigen::Matrix3Xd x_target(3, n), x_ref(3, n);
  for (size_t k = 0; k < n; ++k) {
    // The reference body origin seen by the target: T_target X^-1 = M T_ref.
    x_target.col(static_cast<long>(k)) = (matched.T_est[k] * X_inv).translation();
    x_ref.col(static_cast<long>(k)) = matched.T_ref[k].translation();
  }
  auto fit = Umeyama(x_target, x_ref, /*with_scale=*/false);
  if (!fit.ok()) return fit.error();
  FrameAlignment a;
  a.n = n;
  a.T_ref_target.linear() = fit->R;
  a.T_ref_target.translation() = fit->t;
  double before = 0, after = 0;
  for (size_t k = 0; k < n; ++k) {
    const auto c = static_cast<long>(k);
    before += (x_ref.col(c) - x_target.col(c)).squaredNorm();
    after += (x_ref.col(c) - a.T_ref_target * Eigen::Vector3d(x_target.col(c))).squaredNorm();
  }
  a.rms_before_m = std::sqrt(before / static_cast<double>(n));
  a.rms_after_m = std::sqrt(after / static_cast<double>(n));
  return a;
}

bool HandEyeOptions::IsValid(std::string* why) const {
  const auto fail = [&](const char* m) {
    if (why) *why = m;
    return false;
  };
  if (pair_step == 0 && !(pair_dt_s > 0)) return fail("pair_dt_s must be positive");
  if (!(min_rotation_deg >= 0 && min_rotation_deg < kMaxPairRotationDeg))
    return fail("min_rotation_deg must be in [0, 150)");
  return true;
}

Result<Eigen::Isometry3d> SolveHandEye(const std::vector<Eigen::Isometry3d>& A,
                                       const std::vector<Eigen::Isometry3d>& B) {
  if (A.size() != B.size()) return Invalid("hand-eye: motion lists differ in size");
  if (A.size() < 2) return Invalid("hand-eye: needs at least 2 motion pairs");
  // Rotation (Park & Martin 1994): alpha_i = R_X beta_i; Kabsch on H = sum beta_i alpha_i^T.
  Eigen::Matrix3d H = Eigen::Matrix3d::Zero();
  for (size_t i = 0; i < A.size(); ++i) H += Log(B[i].linear()) * Log(A[i].linear()).transpose();
  const Eigen::JacobiSVD<Eigen::Matrix3d> svd(H, Eigen::ComputeFullU | Eigen::ComputeFullV);
  const Eigen::Vector3d s = svd.singularValues();
  if (!(s(1) > kMinAxisSpread * s(0))) {
    return Invalid(
        "hand-eye: the motions rotate about one axis only; the mounting rotation is "
        "unobservable (the survey needs turns about two different axes)");
  }
  Eigen::Matrix3d D = Eigen::Matrix3d::Identity();
  D(2, 2) = (svd.matrixV() * svd.matrixU().transpose()).determinant() < 0 ? -1.0 : 1.0;
  const Eigen::Matrix3d R_X = svd.matrixV() * D * svd.matrixU().transpose();
  // Translation: (R_A_i - I) t_X = R_X t_B_i - t_A_i, stacked, least squares.
  Eigen::MatrixXd C(3 * A.size(), 3);
  Eigen::VectorXd d(3 * A.size());
  for (size_t i = 0; i < A.size(); ++i) {
    const auto r = static_cast<long>(3 * i);
    C.block<3, 3>(r, 0) = A[i].linear() - Eigen::Matrix3d::Identity();
    d.segment<3>(r) = R_X * B[i].translation() - A[i].translation();
  }
  const Eigen::JacobiSVD<Eigen::MatrixXd> ls(C, Eigen::ComputeThinU | Eigen::ComputeThinV);
  const Eigen::VectorXd cs = ls.singularValues();
  if (!(cs(2) > kMinTranslationConditioning * cs(0)))
    return Invalid("hand-eye: the lever arm is unobservable (rotation axes all parallel)");
  Eigen::Isometry3d X = Eigen::Isometry3d::Identity();
  X.linear() = R_X;
  X.translation() = ls.solve(d);
  return X;
}

Result<HandEyeResult> CalibrateHandEye(const MatchedPoses& matched, const HandEyeOptions& config) {
  std::string why;
  if (!config.IsValid(&why)) return Invalid(why);
  const bool by_time = config.pair_step == 0;
  if (by_time && matched.t_s.empty())
    return Invalid("hand-eye: trajectories without times need pair_step");
  const size_t n = matched.size();
  std::vector<Eigen::Isometry3d> A, B;
  size_t j = 0;
  for (size_t i = 0; i < n; ++i) {
    // Pair i with the pose pair_step later, or the first one pair_dt_s later.
    if (by_time) {
      j = std::max(j, i + 1);
      while (j < n && matched.t_s[j] - matched.t_s[i] < config.pair_dt_s) ++j;
    } else {
      j = i + config.pair_step;
    }
    if (j >= n) break;
    const Eigen::Isometry3d a = matched.T_ref[i].inverse() * matched.T_ref[j];
    const double angle_deg = AngleDeg(a.linear());
    if (angle_deg < config.min_rotation_deg || angle_deg > kMaxPairRotationDeg) continue;
    A.push_back(a);
    B.push_back(matched.T_est[i].inverse() * matched.T_est[j]);
  }
  if (A.size() < 2) {
    return Invalid("hand-eye: only " + std::to_string(A.size()) +
                   " motion pair(s) rotate by at least " + Num(config.min_rotation_deg) +
                   " deg; need 2 or more");
  }
  auto X = SolveHandEye(A, B);
  if (!X.ok()) return X.error();
  HandEyeResult r;
  r.T_refbody_targetbody = *X;
  r.pairs = A.size();
  double rb = 0, ra = 0, tb = 0, ta = 0;
  for (size_t i = 0; i < A.size(); ++i) {
    const Eigen::Isometry3d before = A[i].inverse() * B[i];
    const Eigen::Isometry3d after = (A[i] * *X).inverse() * (*X * B[i]);
    rb += std::pow(AngleDeg(before.linear()), 2);
    ra += std::pow(AngleDeg(after.linear()), 2);
    tb += before.translation().squaredNorm();
    ta += after.translation().squaredNorm();
  }
  const double m = static_cast<double>(A.size());
  r.rot_rms_before_deg = std::sqrt(rb / m);
  r.rot_rms_after_deg = std::sqrt(ra / m);
  r.trans_rms_before_m = std::sqrt(tb / m);
  r.trans_rms_after_m = std::sqrt(ta / m);
  return r;
}

Eigen::Vector3d RollPitchYawRad(const Eigen::Matrix3d& R) {
  return {std::atan2(R(2, 1), R(2, 2)), std::asin(std::clamp(-R(2, 0), -1.0, 1.0)),
          std::atan2(R(1, 0), R(0, 0))};
}

}  // namespace strata::ingest
