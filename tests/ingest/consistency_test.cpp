// Cross-pass consistency (ingest/consistency.h): passes found at the turns of a lawnmower
// trajectory, and on the simulated `small` survey the metric small along the true
// trajectory and equal to a known vertical offset between the passes of a perturbed one.
#include "strata/ingest/consistency.h"

#include <gtest/gtest.h>
#include <unistd.h>

#include <cmath>
#include <filesystem>
#include <numbers>

#include "small_survey.h"

namespace strata::ingest {
namespace {

namespace fs = std::filesystem;

/// Four 50 m lines along x, 6 m apart, joined by half-circle turns, at 2 m/s.
PoseTrajectory Lawnmower() {
  std::vector<double> t;
  std::vector<Pose> p;
  double time = 0;
  auto add = [&](double x, double y) {
    t.push_back(time);
    Pose pose;
    pose.p_map = {x, y, 0};
    p.push_back(pose);
    time += 0.1;
  };
  for (int line = 0; line < 4; ++line) {
    const double y = 6.0 * line;
    const bool east = line % 2 == 0;
    for (int i = 0; i < 250; ++i) add(east ? 0.2 * i : 50 - 0.2 * i, y);
    if (line == 3) break;
    // Turn: a half circle of radius 3 m (9.4 m at 0.2 m per step).
    for (int i = 1; i < 47; ++i) {
      const double a = std::numbers::pi * i / 47;
      add(east ? 50 + 3 * std::sin(a) : -3 * std::sin(a), y + 3 - 3 * std::cos(a));
    }
  }
  return PoseTrajectory(std::move(t), std::move(p));
}

TEST(Consistency, PassesAreTheLinesBetweenTheTurns) {
  const auto passes = SplitPasses(Lawnmower(), {});
  std::vector<ConsistencyPass> used;
  for (const auto& p : passes)
    if (p.used) used.push_back(p);
  ASSERT_EQ(used.size(), 4u);
  for (size_t i = 0; i < used.size(); ++i) {
    EXPECT_NEAR(used[i].course_deg, i % 2 == 0 ? 90 : 270, 5) << i;  // a turn's start is in
    EXPECT_GT(used[i].length_m, 44) << i;  // 50 m less the part inside the turn windows
    EXPECT_LT(used[i].length_m, 56) << i;
  }
  // Passes tile the trajectory in time.
  for (size_t i = 1; i < passes.size(); ++i) EXPECT_EQ(passes[i].t0_s, passes[i - 1].t1_s);
}

class ConsistencySim : public SmallSurvey {};

TEST_F(ConsistencySim, TheTrueTrajectoryIsConsistentAndAnOffsetShowsAsItself) {
  const PoseTrajectory truth = Truth();
  auto r = EvaluateConsistency(Log(), truth);
  ASSERT_TRUE(r.ok()) << r.error().message;
  int used = 0;
  for (const auto& p : r->passes) used += p.used;
  EXPECT_GE(used, 4);
  EXPECT_GT(r->cells, 1000u);
  // Sounding noise and outliers only: centimetres.
  EXPECT_LT(r->median_abs_m, 0.03);
  EXPECT_LT(r->rms_m, 0.10);

  // The passes after the middle of the survey 0.30 m higher: pairs across the two groups
  // differ by 0.30 m, pairs within a group by the noise.
  const double t_mid = (truth.front_time() + truth.back_time()) / 2;
  std::vector<double> t = truth.times();
  std::vector<Pose> p = truth.poses();
  // At the start of the first line after the middle, so that no pass is cut in two.
  double split = truth.back_time();
  for (const auto& pass : r->passes)
    if (pass.used && pass.t0_s >= t_mid) split = std::min(split, pass.t0_s);
  for (size_t i = 0; i < t.size(); ++i)
    if (t[i] >= split) p[i].p_map.z() += 0.30;
  auto off = EvaluateConsistency(Log(), PoseTrajectory(t, p));
  ASSERT_TRUE(off.ok()) << off.error().message;
  EXPECT_GT(off->rms_m, 0.2);
  EXPECT_NEAR(off->p95_abs_m, 0.30 + r->p95_abs_m, 0.1);
  EXPECT_GT(off->median_abs_m, 0.2) << "most overlapping pairs cross the split";
}

TEST_F(ConsistencySim, BadOptionsAndNoOverlapAreErrors) {
  ConsistencyOptions bad;
  bad.cell_m = 0;
  auto r = EvaluateConsistency(Log(), Truth(), bad);
  ASSERT_FALSE(r.ok());
  EXPECT_EQ(r.error().code, ErrorCode::kInvalidArgument);
  // One pass only (everything after the first turn left out): nothing to compare.
  ConsistencyOptions one;
  one.min_pass_length_m = 1e6;
  auto none = EvaluateConsistency(Log(), Truth(), one);
  ASSERT_FALSE(none.ok());
  EXPECT_EQ(none.error().code, ErrorCode::kNotFound);
  auto missing = EvaluateConsistency((dir_ / "nope.slog").string(), Truth());
  ASSERT_FALSE(missing.ok());
  EXPECT_NE(missing.error().message.find("nope.slog"), std::string::npos);
}

}  // namespace
}  // namespace strata::ingest
