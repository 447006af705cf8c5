// Continuous-time SLAM (ingest/slam.h) on the simulated `small` survey: a smooth drift
// injected over the middle passes (an "outage", its covariance large there) is corrected
// toward the truth; the true trajectory stays where it is; bad input is a clear error.
#include "strata/ingest/slam.h"

#include <gtest/gtest.h>
#include <unistd.h>

#include <cmath>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <iomanip>
#include <numbers>

#include "small_survey.h"
#include "strata/ingest/evaluation.h"

namespace strata::ingest {
namespace {

namespace fs = std::filesystem;

class SlamSim : public SmallSurvey {
 protected:
  static double ApeRms(const PoseTrajectory& est, const PoseTrajectory& ref) {
    auto m = Associate(ToEvalTrajectory(ref), ToEvalTrajectory(est));
    EXPECT_TRUE(m.ok());
    auto r = ComputeApe(*m, {});
    EXPECT_TRUE(r.ok());
    return r->stats.rmse;
  }
};

/// The interval of the used passes after the first and before the last: the "outage".
void OutageInterval(const PoseTrajectory& truth, double& ta, double& tb) {
  std::vector<ConsistencyPass> used;
  for (const auto& p : SplitPasses(truth, {}))
    if (p.used) used.push_back(p);
  ASSERT_GE(used.size(), 4u);
  ta = used[1].t0_s;
  tb = used[used.size() - 2].t1_s;
}

/// A covariance sidecar as strata localize writes it: position sigma `inside` in (ta, tb),
/// `outside` elsewhere, attitude 0.1 degrees.
void WriteCov(const fs::path& path, const PoseTrajectory& truth, double ta, double tb,
              double inside, double outside) {
  std::ofstream f(path);
  f << std::fixed << std::setprecision(6);
  for (double time = truth.front_time(); time <= truth.back_time(); time += 0.5) {
    const double s = time > ta && time < tb ? inside : outside;
    f << "{\"t\":" << time << ",\"cov\":[";
    for (int k = 0; k < 36; ++k) {
      const int r = k / 6, c = k % 6;
      f << (k ? "," : "") << (r != c ? 0.0 : r < 3 ? s * s : 0.0017 * 0.0017);
    }
    f << "]}\n";
  }
}

TEST_F(SlamSim, ASmoothDriftInAnOutageIsCorrectedTowardTheTruth) {
  const PoseTrajectory truth = Truth();
  double ta = 0, tb = 0;
  OutageInterval(truth, ta, tb);
  // Drift ramping from 0 to (0.4, 0.3, 0.3) m and back over the middle passes.
  std::vector<double> t = truth.times();
  std::vector<Pose> p = truth.poses();
  for (size_t i = 0; i < t.size(); ++i)
    if (t[i] > ta && t[i] < tb)
      p[i].p_map +=
          std::sin(std::numbers::pi * (t[i] - ta) / (tb - ta)) * Eigen::Vector3d(0.4, 0.3, 0.3);
  const PoseTrajectory drifted(t, p);
  // The covariance sidecar strata localize would write: 3 cm outside, 1 m inside.
  const fs::path cov = dir_ / "drifted.cov.jsonl";
  WriteCov(cov, truth, ta, tb, 1.0, 0.03);
  SlamOptions o;
  auto sigmas = ReadCovSigmas(cov.string());
  ASSERT_TRUE(sigmas.ok()) << sigmas.error().message;
  o.prior_sigmas = *sigmas;
  auto r = CorrectDrift(Log(), drifted, o);
  ASSERT_TRUE(r.ok()) << r.error().message;
  const double before = ApeRms(drifted, truth), after = ApeRms(r->trajectory, truth);
  std::printf("APE rms %.4f -> %.4f m; consistency %.4f -> %.4f m; %zu iterations, %.1f s\n",
              before, after, r->report.consistency_before.rms_m, r->report.consistency_after.rms_m,
              r->report.iterations.size(), r->report.seconds);
  std::printf("%s\n", SlamReportJson(r->report).c_str());
  ASSERT_EQ(r->trajectory.size(), drifted.size());
  EXPECT_EQ(r->trajectory.times(), drifted.times());
  EXPECT_LT(after, before / 5);  // issue 9 asks 5x on bejanca; this drift gives ~11x
  ASSERT_TRUE(r->report.consistency_evaluated);
  EXPECT_LT(r->report.consistency_after.rms_m, r->report.consistency_before.rms_m);
}

TEST_F(SlamSim, TheTrueTrajectoryStays) {
  const PoseTrajectory truth = Truth();
  // With the default prior (no covariance sidecar: 10 cm, 0.5 degrees) and with the
  // sigmas of good GNSS (3 cm): the soundings' own small disagreement moves the poses by
  // millimetres only (most at the turns, between the passes).
  const fs::path cov = dir_ / "truth.cov.jsonl";
  WriteCov(cov, truth, 0, 0, 0.03, 0.03);
  for (const bool with_cov : {false, true}) {
    SlamOptions o;
    o.evaluate_consistency = false;
    if (with_cov) o.prior_sigmas = *ReadCovSigmas(cov.string());
    auto r = CorrectDrift(Log(), truth, o);
    ASSERT_TRUE(r.ok()) << r.error().message;
    const double after = ApeRms(r->trajectory, truth);
    std::printf("%s: APE rms of the corrected truth %.4f m, max correction %.4f m, %.1f s\n",
                with_cov ? "3 cm prior" : "default prior", after, r->report.max_correction_pos_m,
                r->report.seconds);
    EXPECT_LT(after, with_cov ? 0.007 : 0.010);  // measured 4.8 and 7.4 mm
    EXPECT_LT(r->report.max_correction_pos_m, with_cov ? 0.02 : 0.04);
  }
}

TEST_F(SlamSim, AMountMisalignmentIsEstimatedAndTheTrajectoryStays) {
  // The same survey with the multibeam's mounting in the header wrong by 0.5 degrees
  // (sim::BelievedMounts: about the axis (1, 0.5, 0.25)), processed with the true poses.
  const fs::path mis = dir_ / "misaligned";
  sim::SimOptions c;
  ASSERT_TRUE(sim::ScenarioConfig("small", c));
  c.misalign_deg = 0.5;
  ASSERT_TRUE(sim::Simulate(c, mis.string()).ok());
  const std::string log = (mis / "survey.slog").string();
  const PoseTrajectory truth = Truth();
  SlamOptions o;
  o.estimate_boresight = true;
  auto r = CorrectDrift(log, truth, o);
  ASSERT_TRUE(r.ok()) << r.error().message;
  // The correction undoes the error: minus 0.5 degrees about that axis.
  const Eigen::Vector3d expected = -0.5 * M_PI / 180 * Eigen::Vector3d(1, 0.5, 0.25).normalized();
  const Eigen::Vector3d found = r->report.boresight_rad;
  const double after = ApeRms(r->trajectory, truth);
  std::printf(
      "boresight found (%.3f %.3f %.3f) deg, expected (%.3f %.3f %.3f); APE %.4f m; "
      "consistency %.4f -> %.4f m\n",
      found.x() * 180 / M_PI, found.y() * 180 / M_PI, found.z() * 180 / M_PI,
      expected.x() * 180 / M_PI, expected.y() * 180 / M_PI, expected.z() * 180 / M_PI, after,
      r->report.consistency_before.rms_m, r->report.consistency_after.rms_m);
  EXPECT_TRUE(r->report.boresight_estimated);
  EXPECT_LT((found - expected).norm(), 0.1 * M_PI / 180);
  // The poses were right: they stay (the mount takes the error), as in TheTrueTrajectoryStays.
  EXPECT_LT(after, 0.010);
  ASSERT_TRUE(r->report.consistency_evaluated);
  EXPECT_LT(r->report.consistency_after.rms_m, 0.8 * r->report.consistency_before.rms_m);
  // Without the boresight unknown the trajectory is bent to make up for the mount.
  o.estimate_boresight = false;
  o.evaluate_consistency = false;
  auto bent = CorrectDrift(log, truth, o);
  ASSERT_TRUE(bent.ok()) << bent.error().message;
  EXPECT_FALSE(bent->report.boresight_estimated);
  EXPECT_GT(ApeRms(bent->trajectory, truth), after);
}

TEST_F(SlamSim, BadInputIsAClearError) {
  const PoseTrajectory truth = Truth();
  SlamOptions o;
  o.evaluate_consistency = false;
  // One pass only: nothing overlaps.
  o.consistency.min_pass_length_m = 1e6;
  auto one = CorrectDrift(Log(), truth, o);
  ASSERT_FALSE(one.ok());
  EXPECT_EQ(one.error().code, ErrorCode::kNotFound) << one.error().message;
  o.consistency.min_pass_length_m = 10;
  // A trajectory covering the first third of the log only.
  std::vector<double> t;
  std::vector<Pose> p;
  const double end = truth.front_time() + (truth.back_time() - truth.front_time()) / 3;
  for (size_t i = 0; i < truth.size() && truth.times()[i] < end; ++i) {
    t.push_back(truth.times()[i]);
    p.push_back(truth.poses()[i]);
  }
  auto part = CorrectDrift(Log(), PoseTrajectory(t, p), o);
  ASSERT_FALSE(part.ok());
  EXPECT_EQ(part.error().code, ErrorCode::kInvalidArgument);
  EXPECT_NE(part.error().message.find("does not cover"), std::string::npos) << part.error().message;
  // A missing log.
  auto missing = CorrectDrift((dir_ / "nope.slog").string(), truth, o);
  ASSERT_FALSE(missing.ok());
  EXPECT_NE(missing.error().message.find("nope.slog"), std::string::npos);
  // Options out of range.
  SlamOptions bad;
  bad.node_spacing_s = 0;
  auto b = CorrectDrift(Log(), truth, bad);
  ASSERT_FALSE(b.ok());
  EXPECT_EQ(b.error().code, ErrorCode::kInvalidArgument);
  // A malformed covariance sidecar names its line.
  const fs::path cov = dir_ / "bad.cov.jsonl";
  std::ofstream(cov) << "{\"t\":1,\"cov\":[1,2]}\n";
  auto s = ReadCovSigmas(cov.string());
  ASSERT_FALSE(s.ok());
  EXPECT_NE(s.error().message.find("bad.cov.jsonl:1"), std::string::npos) << s.error().message;
}

}  // namespace
}  // namespace strata::ingest
