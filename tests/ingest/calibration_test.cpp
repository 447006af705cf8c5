// Extrinsic calibration from trajectories: known frame offset M and mounting X recovered
// from noiseless synthetic data, T_target = M * T_ref * X.
#include "strata/ingest/calibration.h"

#include <gtest/gtest.h>

#include <cmath>

#include "strata/mapping/frames.h"

namespace {

using strata::ingest::EvalTrajectory;
using strata::ingest::HandEyeOptions;
using strata::ingest::MatchedPoses;

constexpr double kDeg = M_PI / 180.0;

Eigen::Isometry3d Transform(double roll_deg, double pitch_deg, double yaw_deg,
                            const Eigen::Vector3d& t) {
  Eigen::Isometry3d T = Eigen::Isometry3d::Identity();
  T.linear() =
      strata::mapping::QuatFromRollPitchYaw(roll_deg * kDeg, pitch_deg * kDeg, yaw_deg * kDeg)
          .toRotationMatrix();
  T.translation() = t;
  return T;
}

// 60 s at 10 Hz: turning, pitching and rolling (rich rotation), or yaw only (planar).
EvalTrajectory Reference(bool planar = false) {
  EvalTrajectory tr;
  for (int k = 0; k < 600; ++k) {
    const double t = 0.1 * k;
    const double roll = planar ? 0 : 0.5 * std::sin(0.23 * t + 1);
    const double pitch = planar ? 0 : 0.4 * std::sin(0.31 * t);
    Eigen::Isometry3d T = Eigen::Isometry3d::Identity();
    T.linear() = strata::mapping::QuatFromRollPitchYaw(roll, pitch, 0.5 * t).toRotationMatrix();
    T.translation() = Eigen::Vector3d(20 * std::sin(0.05 * t), 15 * std::sin(0.08 * t),
                                      -5 - 2 * std::cos(0.1 * t));
    tr.t_s.push_back(1.7e9 + t);
    tr.T_map_body.push_back(T);
  }
  return tr;
}

MatchedPoses Target(const EvalTrajectory& ref, const Eigen::Isometry3d& M,
                    const Eigen::Isometry3d& X) {
  EvalTrajectory target = ref;
  for (auto& T : target.T_map_body) T = M * T * X;
  for (double& t : target.t_s) t += 0.002;  // a different clock, within --max-diff
  auto m = strata::ingest::Associate(ref, target, 0.01);
  if (!m.ok()) throw std::runtime_error(m.error().message);
  return *m;
}

double Distance(const Eigen::Isometry3d& a, const Eigen::Isometry3d& b) {
  return (a.matrix() - b.matrix()).cwiseAbs().maxCoeff();
}

const Eigen::Isometry3d kM = Transform(1, -2, 30, {100, -50, 3});     // T_targetmap_refmap
const Eigen::Isometry3d kX = Transform(2, -3, 90, {0.5, -0.2, 1.1});  // T_refbody_targetbody

TEST(Calibration, HandEyeRecoversTheMountingExactly) {
  const auto m = Target(Reference(), kM, kX);
  ASSERT_EQ(m.size(), 600u);
  for (const HandEyeOptions config : {HandEyeOptions{}, HandEyeOptions{1.0, 7, 5.0}}) {
    const auto he = strata::ingest::CalibrateHandEye(m, config);
    ASSERT_TRUE(he.ok()) << he.error().message;
    EXPECT_GT(he->pairs, 100u);
    EXPECT_LT(Distance(he->T_refbody_targetbody, kX), 1e-6);
    EXPECT_LT(he->rot_rms_after_deg, 1e-6);
    EXPECT_LT(he->trans_rms_after_m, 1e-6);
    EXPECT_GT(he->rot_rms_before_deg, 1.0);
    EXPECT_GT(he->trans_rms_before_m, 0.1);
  }
}

TEST(Calibration, AlignmentRecoversTheFrameOffsetExactly) {
  const auto m = Target(Reference(), kM, kX);
  const auto he = strata::ingest::CalibrateHandEye(m, {});
  ASSERT_TRUE(he.ok()) << he.error().message;
  // Lever arm removed with the hand-eye X: exact.
  const auto a = strata::ingest::AlignFrames(m, he->T_refbody_targetbody);
  ASSERT_TRUE(a.ok()) << a.error().message;
  EXPECT_EQ(a->n, 600u);
  EXPECT_LT(Distance(a->T_ref_target, kM.inverse()), 1e-6);
  EXPECT_LT(a->rms_after_m, 1e-6);
  EXPECT_GT(a->rms_before_m, 10.0);
  // Raw positions: the 1.2 m lever arm turns with the body and cannot be fitted away.
  const auto raw = strata::ingest::AlignFrames(m);
  ASSERT_TRUE(raw.ok());
  EXPECT_GT(raw->rms_after_m, 0.3);
  // Without a lever arm raw positions suffice.
  Eigen::Isometry3d X_rot = kX;
  X_rot.translation().setZero();
  const auto b = strata::ingest::AlignFrames(Target(Reference(), kM, X_rot));
  ASSERT_TRUE(b.ok());
  EXPECT_LT(Distance(b->T_ref_target, kM.inverse()), 1e-6);
  EXPECT_LT(b->rms_after_m, 1e-6);
}

TEST(Calibration, YawOnlyMotionLeavesTheMountingUnobservable) {
  const auto m = Target(Reference(/*planar=*/true), kM, kX);
  const auto he = strata::ingest::CalibrateHandEye(m, {});
  ASSERT_FALSE(he.ok());
  EXPECT_NE(he.error().message.find("one axis"), std::string::npos) << he.error().message;
  // Still moving too little to turn: no pairs.
  HandEyeOptions still;
  still.min_rotation_deg = 60;
  EXPECT_FALSE(strata::ingest::CalibrateHandEye(Target(Reference(), kM, kX), still).ok());
}

TEST(Calibration, SolveHandEyeRejectsBadInput) {
  EXPECT_FALSE(strata::ingest::SolveHandEye({kX, kX}, {kX}).ok());
  EXPECT_FALSE(strata::ingest::SolveHandEye({kX}, {kX}).ok());
}

TEST(Calibration, RollPitchYawRoundTrips) {
  for (const auto& rpy : {Eigen::Vector3d(10, -20, 135), Eigen::Vector3d(-170, 80, -45)}) {
    const Eigen::Matrix3d R = Transform(rpy.x(), rpy.y(), rpy.z(), {0, 0, 0}).linear();
    const Eigen::Vector3d got = strata::ingest::RollPitchYawRad(R) / kDeg;
    EXPECT_LT((got - rpy).norm(), 1e-9) << got.transpose();
  }
}

}  // namespace
