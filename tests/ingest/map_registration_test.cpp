// Scan-to-map registration (ingest/map_registration.h) on analytic surfaces integrated
// into a TSDF: a known offset over a textured surface is recovered; on a flat floor only
// the constrained direction moves (no sliding); a step beyond the covariance is refused.
#include "strata/ingest/map_registration.h"

#include <gtest/gtest.h>

#include <cmath>

namespace strata::ingest {
namespace {

using Mat6 = Eigen::Matrix<double, 6, 6>;

/// The surface z = h(x, y): flat, or an "egg crate" of 0.5 m amplitude and 8 m wavelength.
double Height(double x, double y, bool textured) {
  return textured ? 0.5 * std::sin(0.785 * x) * std::cos(0.785 * y) : 0.0;
}

/// Points of the surface under a sonar at (cx, cy, 10), on a 0.1 m grid of half size `half`.
std::vector<Eigen::Vector3f> Swath(double cx, double cy, double half, bool textured,
                                   const Eigen::Vector3d& offset = Eigen::Vector3d::Zero()) {
  std::vector<Eigen::Vector3f> pts;
  for (double x = cx - half; x <= cx + half + 1e-9; x += 0.1)
    for (double y = cy - half; y <= cy + half + 1e-9; y += 0.1)
      pts.emplace_back((Eigen::Vector3d(x, y, Height(x, y, textured)) + offset).cast<float>());
  return pts;
}

/// A map of the surface: seen four times from a grid of sonar positions.
mapping::TsdfVolume Map(bool textured) {
  mapping::TsdfVolume map;
  for (int pass = 0; pass < 4; ++pass)
    for (double cx = -6; cx <= 6; cx += 4)
      for (double cy = -6; cy <= 6; cy += 4) {
        const auto pts = Swath(cx, cy, 2.2, textured);
        map.IntegrateRays({{Eigen::Vector3d(cx, cy, 10), &pts, 1.0f}});
      }
  (void)map.TakeChanges();
  return map;
}

/// A window of three scans of the surface seen from positions whose poses are wrong by
/// `pose_error` (so their soundings are shifted by it).
void Window(bool textured, const Eigen::Vector3d& pose_error, std::vector<PreparedScan>& scans,
            std::vector<Pose>& poses) {
  for (int k = 0; k < 3; ++k) {
    const Eigen::Vector3d truth(-1.0 + k, 0.5, 10);
    PreparedScan s;
    s.t_s = 100 + k;
    s.origin_map = truth + pose_error;
    s.points_map = Swath(truth.x(), truth.y(), 3.0, textured, pose_error);
    scans.push_back(std::move(s));
    Pose p;
    p.p_map = truth + pose_error;
    poses.push_back(p);
  }
}

Mat6 Diag(double pos_m, double rot_rad) {
  Mat6 c = Mat6::Zero();
  c.diagonal() << Eigen::Vector3d::Constant(pos_m * pos_m),
      Eigen::Vector3d::Constant(rot_rad * rot_rad);
  return c;
}

PoseCovAt Sigmas(double pos_m, double rot_rad) {
  const Mat6 c = Diag(pos_m, rot_rad);
  return [c](double) { return c; };
}

TEST(MapRegistration, RecoversAKnownOffsetOverATexturedSurface) {
  const auto map = Map(true);
  const Eigen::Vector3d error(0.15, -0.10, 0.08);
  std::vector<PreparedScan> scans;
  std::vector<Pose> poses;
  Window(true, error, scans, poses);
  MapRegistrar reg({}, Sigmas(0.3, 0.01), Diag(0.1, 0.01));
  reg.Register(map, scans, poses);
  ASSERT_EQ(reg.stats().accepted, 1u);
  const Eigen::Vector3d v = reg.correction().tail<3>();
  EXPECT_LT((v + error).norm(), 0.02) << v.transpose();
  EXPECT_LT(reg.correction().head<3>().norm(), 0.002);
  // The window's poses and soundings moved with it.
  EXPECT_LT((poses[1].p_map - Eigen::Vector3d(0, 0.5, 10)).norm(), 0.02);
  const Eigen::Vector3f x = scans[1].points_map[scans[1].points_map.size() / 2];
  EXPECT_NEAR(x.z(), Height(x.x(), x.y(), true), 0.02);
  // The next pose comes out corrected too, and the covariance shrank.
  Pose next;
  next.p_map = Eigen::Vector3d(3, 0.5, 10) + error;
  EXPECT_LT((reg.Corrected(next).p_map - Eigen::Vector3d(3, 0.5, 10)).norm(), 0.02);
  EXPECT_LT(reg.covariance()(3, 3), 0.3 * 0.3 / 10);
}

TEST(MapRegistration, OnAFlatFloorOnlyTheHeightMoves) {
  const auto map = Map(false);
  const Eigen::Vector3d error(0.3, 0.2, 0.1);
  std::vector<PreparedScan> scans;
  std::vector<Pose> poses;
  Window(false, error, scans, poses);
  MapRegistrar reg({}, Sigmas(0.5, 0.01), Diag(0.1, 0.01));
  reg.Register(map, scans, poses);
  ASSERT_EQ(reg.stats().accepted, 1u);
  const Eigen::Vector3d v = reg.correction().tail<3>();
  EXPECT_NEAR(v.z(), -0.1, 0.01);
  // Nothing constrains x and y: they keep the prior (no sliding) and its uncertainty.
  EXPECT_LT(std::abs(v.x()), 0.01);
  EXPECT_LT(std::abs(v.y()), 0.01);
  EXPECT_GT(reg.covariance()(3, 3), 0.9 * 0.25);
  EXPECT_LT(reg.covariance()(5, 5), 0.01 * 0.25);
}

TEST(MapRegistration, AStepBeyondTheCovarianceIsRefused) {
  const auto map = Map(true);
  std::vector<PreparedScan> scans;
  std::vector<Pose> poses;
  Window(true, Eigen::Vector3d(0.0, 0.0, 0.3), scans, poses);  // 30 cm, sigma 3 cm
  const auto before = scans[0].points_map;
  MapRegistrar reg({}, Sigmas(0.03, 0.001), Diag(0.03, 0.001));
  reg.Register(map, scans, poses);
  EXPECT_EQ(reg.stats().accepted, 0u);
  EXPECT_EQ(reg.stats().refused_gate, 1u);
  EXPECT_EQ(reg.correction().norm(), 0.0);
  EXPECT_EQ(scans[0].points_map, before);
  // Soundings off the map: too few to align to, refused as such.
  std::vector<PreparedScan> away;
  std::vector<Pose> away_poses;
  Window(true, Eigen::Vector3d(200, 0, 0), away, away_poses);
  reg.Register(map, away, away_poses);
  EXPECT_EQ(reg.stats().refused_few_points, 1u);
}

TEST(MapRegistration, AnImprovedLocalizationRestartsTheCorrection) {
  const auto map = Map(true);
  // The localization's sigma is 0.3 m at first, then 1 cm (a fix came back).
  double sigma = 0.3;
  MapRegistrar reg(
      {}, [&sigma](double) { return Diag(sigma, 0.01); }, Diag(0.1, 0.01));
  std::vector<PreparedScan> scans;
  std::vector<Pose> poses;
  Window(true, Eigen::Vector3d(0.15, -0.10, 0.08), scans, poses);
  reg.Register(map, scans, poses);
  ASSERT_EQ(reg.stats().accepted, 1u);
  ASSERT_GT(reg.correction().tail<3>().norm(), 0.1);
  // Now the localization is right to 1 cm: the old correction is not kept.
  sigma = 0.01;
  std::vector<PreparedScan> good;
  std::vector<Pose> good_poses;
  Window(true, Eigen::Vector3d::Zero(), good, good_poses);
  for (auto& s : good) s.t_s += 1000;
  reg.Register(map, good, good_poses);
  EXPECT_LT(reg.correction().tail<3>().norm(), 0.01);
  EXPECT_LE(reg.covariance()(3, 3), 0.01 * 0.01);
}

TEST(MapRegistration, ACovarianceThatIsNotOneFallsBackToTheDefault) {
  const auto map = Map(true);
  Mat6 nan = Diag(0.3, 0.01);
  nan(0, 0) = NAN;
  MapRegistrar reg(
      {}, [nan](double) { return nan; }, Diag(0.3, 0.01));
  std::vector<PreparedScan> scans;
  std::vector<Pose> poses;
  const Eigen::Vector3d error(0.15, -0.10, 0.08);
  Window(true, error, scans, poses);
  reg.Register(map, scans, poses);
  EXPECT_EQ(reg.stats().bad_covariance, 1u);
  ASSERT_EQ(reg.stats().accepted, 1u);
  EXPECT_LT((reg.correction().tail<3>() + error).norm(), 0.02);
  EXPECT_TRUE(reg.covariance().allFinite());
}

}  // namespace
}  // namespace strata::ingest
