// Scan-to-map registration (ingest/map_registration.h) on analytic surfaces integrated
// into a TSDF: a known offset over a textured surface is recovered; on a flat floor only
// the constrained direction moves (no sliding); a step beyond the covariance is refused;
// the smoother carries a later window's correction back to the windows before it.
#include "strata/ingest/map_registration.h"

#include <gtest/gtest.h>

#include <cmath>
#include <cstdlib>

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
  // Now the localization is right to 1 cm: the old correction is not kept. The window
  // is prepared as ingest prepares it, at the poses Corrected() gives (the old
  // correction's): the restart takes it back to the localization's poses.
  sigma = 0.01;
  const Eigen::Vector3d old_shift = reg.correction().tail<3>();
  std::vector<PreparedScan> good;
  std::vector<Pose> good_poses;
  Window(true, old_shift, good, good_poses);
  for (size_t i = 0; i < good.size(); ++i) {
    good[i].t_s += 1000;
    Pose loc = good_poses[i];
    loc.p_map -= old_shift;  // the localization's pose: the truth
    ASSERT_LT((reg.Corrected(loc).p_map - good_poses[i].p_map).norm(), 1e-9);
  }
  reg.Register(map, good, good_poses);
  EXPECT_LT(reg.correction().tail<3>().norm(), 0.01);
  // The window's soundings and poses are where the truth has them, not shifted by the
  // forgotten correction.
  EXPECT_LT((good_poses[1].p_map - Eigen::Vector3d(0, 0.5, 10)).norm(), 0.01);
  const Eigen::Vector3f x = good[1].points_map[good[1].points_map.size() / 2];
  EXPECT_NEAR(x.z(), Height(x.x(), x.y(), true), 0.01);
  EXPECT_NEAR(x.x(), 0.0, 3.01);  // a sounding of the window around (0, 0.5)
  EXPECT_LE(reg.covariance()(3, 3), 0.01 * 0.01);
  // Counted, and the smoother's chain is cut there.
  EXPECT_EQ(reg.stats().restarts, 1u);
  ASSERT_EQ(reg.windows().size(), 2u);
  EXPECT_TRUE(reg.windows()[1].restarted);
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

TEST(MapRegistration, TheSmootherIsTheRtsPassOfTheWindows) {
  // Two windows by hand, as the filter records them: the first's posterior is a I with
  // mean 0; the walk adds q I; the second measures m. With F = I the smoothed first is
  // 0 + a / (a + q) (m - 0), and the second is its own posterior.
  const double a = 0.04, q = 0.01;
  std::vector<RegistrationWindow> w(2);
  w[0].t_s = 10;
  w[0].c_prior = w[0].c_post = Eigen::Matrix<double, 6, 1>::Zero();
  w[0].P_post = w[0].P_link = a * Mat6::Identity();
  w[0].restarted = true;
  w[1].t_s = 20;
  w[1].c_prior = Eigen::Matrix<double, 6, 1>::Zero();
  w[1].P_link = (a + q) * Mat6::Identity();
  Eigen::Matrix<double, 6, 1> m;
  m << 0.001, -0.002, 0.003, 0.1, -0.2, 0.05;
  w[1].c_post = m;
  w[1].P_post = 0.001 * Mat6::Identity();
  auto s = SmoothCorrections(w);
  ASSERT_EQ(s.size(), 2u);
  EXPECT_LT((s[0] - a / (a + q) * m).norm(), 1e-9) << s[0].transpose();
  EXPECT_EQ(s[1], m);
  // A restart cuts the chain: the first keeps its own.
  w[1].restarted = true;
  EXPECT_EQ(SmoothCorrections(w)[0], w[0].c_post);
  // The track: linear between the windows' middles, held outside them.
  const CorrectionTrack track({10.0, 20.0}, s);
  EXPECT_LT((track.At(15) - 0.5 * (s[0] + s[1])).norm(), 1e-12);
  EXPECT_EQ(track.At(0), s[0]);
  EXPECT_EQ(track.At(99), s[1]);
  Pose p;
  p.p_map = Eigen::Vector3d(1, 2, 3);
  EXPECT_LT((track.Corrected(p, 20).p_map - (p.p_map + m.tail<3>())).norm(), 1e-12);
  EXPECT_TRUE(SmoothCorrections({}).empty());
}

TEST(MapRegistration, TheSmootherGivesTheLeastSquaresSolutionOfAllWindows) {
  // Six windows with full (non-commuting) covariances, one refused (no information): the
  // RTS pass over the forward filter's records must give the minimiser of the whole
  // problem, prior + walk + every window's information, solved densely.
  constexpr int n = 6, d = 6;
  std::srand(7);
  const auto spd = [](double scale) {
    const Mat6 a = Mat6::Random();
    return Mat6(scale * (a * a.transpose() + 0.5 * Mat6::Identity()));
  };
  const Mat6 P0 = spd(0.01);
  std::vector<Mat6> Q(n), H(n);
  std::vector<Eigen::Matrix<double, 6, 1>> b(n);
  for (int k = 0; k < n; ++k) {
    Q[k] = spd(0.001);
    H[k] = k == 3 ? Mat6::Zero().eval() : spd(100.0);
    b[k] = k == 3 ? Eigen::Matrix<double, 6, 1>::Zero().eval()
                  : Eigen::Matrix<double, 6, 1>::Random().eval();
  }
  // The forward filter, recorded as MapRegistrar records it (information-form updates).
  std::vector<RegistrationWindow> w(n);
  Eigen::Matrix<double, 6, 1> c = Eigen::Matrix<double, 6, 1>::Zero();
  Mat6 P = P0;
  for (int k = 0; k < n; ++k) {
    if (k > 0) P += Q[k];
    w[k].t_s = 10.0 * k;
    w[k].c_prior = c;
    w[k].P_link = P;  // no cap here: the prior
    w[k].restarted = k == 0;
    const Mat6 prior = P;
    P = (prior.inverse() + H[k]).inverse();
    c = P * (prior.inverse() * c + b[k]);
    w[k].c_post = c;
    w[k].P_post = P;
  }
  // The dense problem: min x0' P0^-1 x0 / 2 + sum (x_k - x_k-1)' Q_k^-1 (...) / 2
  //                        + sum (x_k' H_k x_k / 2 - b_k' x_k).
  Eigen::MatrixXd J = Eigen::MatrixXd::Zero(n * d, n * d);
  Eigen::VectorXd r = Eigen::VectorXd::Zero(n * d);
  J.block<d, d>(0, 0) += P0.inverse();
  for (int k = 0; k < n; ++k) {
    J.block<d, d>(k * d, k * d) += H[k];
    r.segment<d>(k * d) += b[k];
    if (k > 0) {
      const Mat6 Qi = Q[k].inverse();
      J.block<d, d>(k * d, k * d) += Qi;
      J.block<d, d>((k - 1) * d, (k - 1) * d) += Qi;
      J.block<d, d>(k * d, (k - 1) * d) -= Qi;
      J.block<d, d>((k - 1) * d, k * d) -= Qi;
    }
  }
  const Eigen::VectorXd x = J.ldlt().solve(r);
  const auto s = SmoothCorrections(w);
  ASSERT_EQ(s.size(), size_t{n});
  for (int k = 0; k < n; ++k) {
    EXPECT_LT((s[k] - x.segment<d>(k * d)).norm(), 1e-9 * (1 + x.norm()))
        << "window " << k << ": " << s[k].transpose() << " vs " << x.segment<d>(k * d).transpose();
  }
  // The forward estimate of the refused window differs from the smoothed one (else this
  // would not test the backward pass).
  EXPECT_GT((w[3].c_post - x.segment<d>(3 * d)).norm(), 1e-3);
}

TEST(MapRegistration, ALaterWindowCorrectsTheWindowsBeforeItOnceSmoothed) {
  const auto map = Map(true);
  const Eigen::Vector3d error(0.15, -0.10, 0.08);
  MapRegistrar reg({}, Sigmas(0.3, 0.01), Diag(0.1, 0.01));
  // First a window off the map (nothing to align to), then one over it, 10 s later, with
  // the same pose error.
  std::vector<PreparedScan> away, scans;
  std::vector<Pose> away_poses, poses;
  Window(true, Eigen::Vector3d(200, 0, 0) + error, away, away_poses);
  reg.Register(map, away, away_poses);
  Window(true, error, scans, poses);
  for (auto& s : scans) s.t_s += 10;
  reg.Register(map, scans, poses);
  ASSERT_EQ(reg.stats().refused_few_points, 1u);
  ASSERT_EQ(reg.stats().accepted, 1u);
  ASSERT_EQ(reg.windows().size(), 2u);
  // Forward, the first window had no correction; smoothed, it has the second's (the walk
  // over 10 s is 1.6 cm, small against the 0.3 m prior).
  EXPECT_EQ(reg.windows()[0].c_post.norm(), 0.0);
  const auto s = SmoothCorrections(reg.windows());
  EXPECT_LT((s[0].tail<3>() + error).norm(), 0.03) << s[0].transpose();
  EXPECT_LT((s[1].tail<3>() + error).norm(), 0.02) << s[1].transpose();
  EXPECT_NEAR(reg.windows()[0].t_s, 101, 1e-9);  // the middle of the window
}

}  // namespace
}  // namespace strata::ingest
