// Point-to-plane ICP (ingest/registration.h): a known rigid transform recovered on an
// analytic surface; on a flat floor the unconstrained directions are refused, not slid
// along; and two passes of the simulated `small` survey, one offset, brought back together.
#include "strata/ingest/registration.h"

#include <gtest/gtest.h>
#include <unistd.h>

#include <cmath>
#include <cstdio>
#include <filesystem>
#include <numbers>
#include <random>

#include "strata/ingest/consistency.h"
#include "strata/sim/simulator.h"

namespace strata::ingest {
namespace {

namespace fs = std::filesystem;
constexpr double kDeg = std::numbers::pi / 180;

/// Soundings of z = f(x, y) on a jittered grid of `step` over [-half, half]^2.
std::vector<Eigen::Vector3f> Sample(double half, double step, unsigned seed, bool flat) {
  std::mt19937 rng(seed);
  std::uniform_real_distribution<double> jitter(-0.5 * step, 0.5 * step);
  std::normal_distribution<double> noise(0, 0.005);
  std::vector<Eigen::Vector3f> out;
  for (double x = -half; x <= half; x += step)
    for (double y = -half; y <= half; y += step) {
      const double px = x + jitter(rng), py = y + jitter(rng);
      const double z = flat ? 0 : 0.8 * std::sin(px / 3) + 0.6 * std::cos(py / 2.3) + 0.05 * px;
      out.emplace_back(px, py, z + noise(rng));
    }
  return out;
}

Eigen::Isometry3d Transform(double roll, double pitch, double yaw, Eigen::Vector3d t) {
  Eigen::Isometry3d T = Eigen::Isometry3d::Identity();
  T.linear() = (Eigen::AngleAxisd(yaw * kDeg, Eigen::Vector3d::UnitZ()) *
                Eigen::AngleAxisd(pitch * kDeg, Eigen::Vector3d::UnitY()) *
                Eigen::AngleAxisd(roll * kDeg, Eigen::Vector3d::UnitX()))
                   .toRotationMatrix();
  T.translation() = t;
  return T;
}

std::vector<Eigen::Vector3f> Apply(const Eigen::Isometry3d& T, std::vector<Eigen::Vector3f> pts) {
  for (auto& p : pts) p = (T * p.cast<double>()).cast<float>();
  return pts;
}

double AngleDeg(const Eigen::Matrix3d& r) { return Eigen::AngleAxisd(r).angle() / kDeg; }

TEST(Registration, RecoversAKnownRigidTransformOnAnAnalyticSurface) {
  const auto target = Sample(12, 0.15, 1, false);
  const Eigen::Isometry3d T_true = Transform(1.0, -0.5, 2.0, {0.4, -0.3, 0.15});
  // Source points in a frame where T_true maps them onto the surface.
  const auto source = Apply(T_true.inverse(), Sample(10, 0.2, 2, false));
  auto r = AlignPointToPlane(source, target);
  ASSERT_TRUE(r.ok()) << r.error().message;
  EXPECT_TRUE(r->converged);
  EXPECT_EQ(r->degenerate_directions, 0) << r->degenerate;
  const Eigen::Isometry3d err = r->T_target_source * T_true.inverse();
  EXPECT_LT(err.translation().norm(), 0.005) << err.translation().transpose();
  EXPECT_LT(AngleDeg(err.linear()), 0.02);
  EXPECT_LT(r->rms_m, 0.02);
}

TEST(Registration, OnAFlatFloorTheUnconstrainedDirectionsAreNotMoved) {
  const auto target = Sample(12, 0.15, 3, true);
  const Eigen::Isometry3d T_true = Transform(0.5, 0.3, 1.0, {0.5, 0.3, 0.2});
  const auto source = Apply(T_true.inverse(), Sample(10, 0.2, 4, true));
  auto r = AlignPointToPlane(source, target);
  ASSERT_TRUE(r.ok()) << r.error().message;
  // A plane fixes height, roll and pitch; never the horizontal position or the heading.
  EXPECT_EQ(r->degenerate_directions, 3) << r->degenerate;
  const Eigen::Isometry3d& T = r->T_target_source;
  // Every source point ends on the floor...
  for (size_t i = 0; i < source.size(); i += 97)
    EXPECT_NEAR((T * source[i].cast<double>()).z(), 0, 0.02) << i;
  // ...without sliding: the horizontal motion and the heading change are only what
  // levelling the tilted source needs (centimetres), not the true 0.58 m and 1 deg.
  Eigen::Vector3d centroid = Eigen::Vector3d::Zero();
  for (const auto& q : source) centroid += q.cast<double>();
  centroid /= static_cast<double>(source.size());
  const Eigen::Vector3d moved = T * centroid - centroid;
  EXPECT_LT(std::hypot(moved.x(), moved.y()), 0.05) << moved.transpose();
  const Eigen::Vector3d x_axis = T.linear() * Eigen::Vector3d::UnitX();
  EXPECT_LT(std::abs(std::atan2(x_axis.y(), x_axis.x())) / kDeg, 0.2) << "the heading moved";
}

TEST(Registration, TooFewPairsIsAnError) {
  const auto target = Sample(5, 0.2, 5, false);
  auto far = Apply(Transform(0, 0, 0, {0, 0, 50}), Sample(5, 0.2, 6, false));
  auto r = AlignPointToPlane(far, target);
  ASSERT_FALSE(r.ok());
  EXPECT_EQ(r.error().code, ErrorCode::kNotFound);
  auto few = AlignPointToPlane({{0, 0, 0}}, target);
  ASSERT_FALSE(few.ok());
  EXPECT_EQ(few.error().code, ErrorCode::kInvalidArgument);
}

TEST(Registration, AKnownRigidOffsetBetweenTwoPassesIsRecovered) {
  const fs::path dir = fs::temp_directory_path() / ("strata-reg-" + std::to_string(::getpid()));
  sim::SimOptions c;
  ASSERT_TRUE(sim::ScenarioConfig("small", c));
  ASSERT_TRUE(sim::Simulate(c, dir.string()).ok());
  const auto truth = *PoseTrajectory::ReadTum((dir / "truth/trajectory.tum").string());
  auto passes = SplitPasses(truth, {});
  // The second line of the survey flown with its poses off by a rigid transform.
  std::vector<int> used;
  for (const auto& pass : passes)
    if (pass.used) used.push_back(pass.id);
  ASSERT_GE(used.size(), 2u);
  const int first = used[0], second = used[1];
  const Eigen::Isometry3d T_off = Transform(0.3, -0.2, 1.5, {0.6, -0.4, 0.25});
  std::vector<double> t = truth.times();
  std::vector<Pose> p = truth.poses();
  for (size_t i = 0; i < t.size(); ++i)
    if (t[i] >= passes[second].t0_s && t[i] < passes[second].t1_s) {
      Eigen::Isometry3d T = Eigen::Isometry3d::Identity();
      T.linear() = p[i].q_map_body.toRotationMatrix();
      T.translation() = p[i].p_map;
      T = T_off * T;
      p[i].p_map = T.translation();
      p[i].q_map_body = Eigen::Quaterniond(T.linear());
    }
  auto good = PointsByPass((dir / "survey.slog").string(), truth, passes);
  auto bad = PointsByPass((dir / "survey.slog").string(), PoseTrajectory(t, p), passes);
  ASSERT_TRUE(good.ok() && bad.ok());
  const auto& target = (*good)[static_cast<size_t>(first)];
  const auto& source = (*bad)[static_cast<size_t>(second)];
  ASSERT_GT(source.size(), 10000u);
  IcpOptions o;
  o.max_correspondence_m = 1.5;
  auto r = AlignPointToPlane(source, target, Eigen::Isometry3d::Identity(), o);
  ASSERT_TRUE(r.ok()) << r.error().message;
  const Eigen::Isometry3d err = r->T_target_source * T_off;  // identity if recovered
  std::printf(
      "pass %d onto pass %d: %zu pairs, %d iterations, residual %.3f m; error %.4f m, "
      "%.4f deg\n",
      second, first, r->correspondences, r->iterations, r->rms_m, err.translation().norm(),
      AngleDeg(err.linear()));
  EXPECT_LT(err.translation().norm(), 0.05)
      << err.translation().transpose() << "; " << r->degenerate;
  EXPECT_LT(AngleDeg(err.linear()), 0.2);
  fs::remove_all(dir);
}

}  // namespace
}  // namespace strata::ingest
