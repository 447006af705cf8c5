// Trajectory evaluation: evo's published numbers on TUM fr1/xyz, and analytic truth.
#include "strata/ingest/evaluation.h"

#include <gtest/gtest.h>
#include <unistd.h>

#include <cmath>
#include <filesystem>
#include <fstream>
#include <nlohmann/json.hpp>
#include <random>

namespace {

using strata::ingest::Alignment;
using strata::ingest::DeltaUnit;
using strata::ingest::EvalTrajectory;
using strata::ingest::PoseErrorOptions;
using strata::ingest::PoseRelation;

const std::string kData = std::string(STRATA_SOURCE_DIR) + "/../shared/data/trajectories/";

Eigen::Isometry3d Pose(const Eigen::Vector3d& p, const Eigen::Quaterniond& q) {
  Eigen::Isometry3d T = Eigen::Isometry3d::Identity();
  T.linear() = q.normalized().toRotationMatrix();
  T.translation() = p;
  return T;
}

// A wiggly, turning trajectory at 10 Hz.
EvalTrajectory Wiggle(size_t n = 200) {
  EvalTrajectory tr;
  for (size_t k = 0; k < n; ++k) {
    const double t = 0.1 * static_cast<double>(k);
    tr.t_s.push_back(1000.0 + t);
    const Eigen::Quaterniond q =
        Eigen::AngleAxisd(0.3 * t, Eigen::Vector3d::UnitZ()) *
        Eigen::AngleAxisd(0.2 * std::sin(t), Eigen::Vector3d::UnitX()) *
        Eigen::AngleAxisd(0.1 * std::cos(0.7 * t), Eigen::Vector3d::UnitY());
    tr.T_map_body.push_back(Pose({3 * std::cos(0.2 * t), 2 * std::sin(0.3 * t), 0.1 * t}, q));
  }
  return tr;
}

TEST(Evaluation, ApeOfFreiburgXyzMatchesEvo) {
  // ../shared/data beside the project root (see its README); skipped where absent.
  std::ifstream in(kData + "expected-ape.json");
  if (!in) GTEST_SKIP() << "shared data not found: " << kData;
  const auto expected = nlohmann::json::parse(in);
  const auto ref = strata::ingest::ReadEvalTrajectory(kData + "freiburg1_xyz-groundtruth.txt",
                                                      strata::ingest::TrajectoryFormat::kTum);
  const auto est = strata::ingest::ReadEvalTrajectory(kData + "freiburg1_xyz-rgbdslam.txt",
                                                      strata::ingest::TrajectoryFormat::kTum);
  ASSERT_TRUE(ref.ok()) << ref.error().message;
  ASSERT_TRUE(est.ok()) << est.error().message;
  const auto matched = strata::ingest::Associate(*ref, *est, 0.01);
  ASSERT_TRUE(matched.ok()) << matched.error().message;
  for (const auto& [name, align] :
       {std::pair{"se3", Alignment::kSe3}, std::pair{"sim3", Alignment::kSim3},
        std::pair{"none", Alignment::kNone}}) {
    SCOPED_TRACE(name);
    PoseErrorOptions config;
    config.align = align;
    const auto r = strata::ingest::ComputeApe(*matched, config);
    ASSERT_TRUE(r.ok()) << r.error().message;
    const auto& e = expected[name];
    EXPECT_EQ(r->stats.n, e["n"].get<size_t>());
    EXPECT_NEAR(r->stats.rmse, e["rmse"].get<double>(), 1e-6);
    EXPECT_NEAR(r->stats.mean, e["mean"].get<double>(), 1e-6);
    EXPECT_NEAR(r->stats.median, e["median"].get<double>(), 1e-6);
    EXPECT_NEAR(r->stats.std, e["std"].get<double>(), 1e-6);
    EXPECT_NEAR(r->stats.min, e["min"].get<double>(), 1e-6);
    EXPECT_NEAR(r->stats.max, e["max"].get<double>(), 1e-6);
    EXPECT_NEAR(r->stats.sse, e["sse"].get<double>(), 1e-6);
    if (align == Alignment::kSim3) {
      EXPECT_NEAR(r->alignment.scale, e["scale"].get<double>(), 1e-6);
    } else {
      EXPECT_EQ(r->alignment.scale, 1.0);
    }
  }
}

TEST(Evaluation, UmeyamaRecoversAKnownSim3) {
  std::mt19937 rng(7);
  std::uniform_real_distribution<double> u(-10, 10);
  Eigen::Matrix3Xd src(3, 50);
  for (int k = 0; k < src.cols(); ++k) src.col(k) = Eigen::Vector3d(u(rng), u(rng), u(rng));
  const Eigen::Matrix3d R =
      Eigen::AngleAxisd(1.1, Eigen::Vector3d(0.3, -0.5, 0.8).normalized()).toRotationMatrix();
  const Eigen::Vector3d t(4.0, -2.5, 7.25);
  for (const double scale : {1.0, 1.7}) {
    const Eigen::Matrix3Xd dst = ((scale * R) * src).colwise() + t;
    const auto s = strata::ingest::Umeyama(src, dst, /*with_scale=*/scale != 1.0);
    ASSERT_TRUE(s.ok()) << s.error().message;
    EXPECT_NEAR(s->scale, scale, 1e-12);
    EXPECT_LT((s->R - R).norm(), 1e-12);
    EXPECT_LT((s->t - t).norm(), 1e-11);
    EXPECT_LT(((*s) * Eigen::Vector3d(src.col(3)) - dst.col(3)).norm(), 1e-11);
  }
  // Collinear points: the rotation about the line is free.
  Eigen::Matrix3Xd line(3, 5);
  for (int k = 0; k < 5; ++k) line.col(k) = Eigen::Vector3d(k, 2 * k, -k);
  EXPECT_FALSE(strata::ingest::Umeyama(line, line, false).ok());
  EXPECT_FALSE(strata::ingest::Umeyama(src, src.leftCols(10), false).ok());
}

TEST(Evaluation, ApeOfATrajectoryAgainstItselfIsZero) {
  const auto tr = Wiggle();
  const auto m = strata::ingest::Associate(tr, tr);
  ASSERT_TRUE(m.ok());
  EXPECT_EQ(m->size(), tr.T_map_body.size());
  for (const auto align : {Alignment::kNone, Alignment::kSe3, Alignment::kSim3}) {
    for (const auto rel : {PoseRelation::kTranslation, PoseRelation::kRotation,
                           PoseRelation::kRotationAngleDeg, PoseRelation::kFull}) {
      PoseErrorOptions config;
      config.align = align;
      config.relation = rel;
      const auto r = strata::ingest::ComputeApe(*m, config);
      ASSERT_TRUE(r.ok()) << r.error().message;
      EXPECT_EQ(r->stats.n, tr.T_map_body.size());
      EXPECT_LT(r->stats.max, 1e-6);
    }
  }
}

TEST(Evaluation, ApeSeesAConstantOffsetAndAlignmentRemovesIt) {
  const auto ref = Wiggle();
  auto est = ref;
  const Eigen::Isometry3d offset =
      Pose({1.0, -2.0, 0.5}, Eigen::Quaterniond(Eigen::AngleAxisd(0.4, Eigen::Vector3d::UnitZ())));
  for (auto& T : est.T_map_body) T = offset * T;
  const auto m = strata::ingest::Associate(ref, est);
  ASSERT_TRUE(m.ok());
  PoseErrorOptions config;
  config.relation = PoseRelation::kRotationAngleDeg;
  auto r = strata::ingest::ComputeApe(*m, config);
  ASSERT_TRUE(r.ok());
  EXPECT_NEAR(r->stats.min, 0.4 * 180 / M_PI, 1e-9);
  EXPECT_NEAR(r->stats.max, 0.4 * 180 / M_PI, 1e-9);
  config.align = Alignment::kSe3;
  config.relation = PoseRelation::kTranslation;
  r = strata::ingest::ComputeApe(*m, config);
  ASSERT_TRUE(r.ok());
  EXPECT_LT(r->stats.max, 1e-9);
  EXPECT_LT((r->alignment.R - offset.linear().transpose()).norm(), 1e-9);
}

TEST(Evaluation, RpeOfATrajectoryWithAConstantOffsetIsZero) {
  const auto ref = Wiggle();
  auto est = ref;
  const Eigen::Isometry3d offset =
      Pose({10.0, 5.0, -3.0},
           Eigen::Quaterniond(Eigen::AngleAxisd(2.0, Eigen::Vector3d(1, 1, 0).normalized())));
  for (auto& T : est.T_map_body) T = offset * T;
  const auto m = strata::ingest::Associate(ref, est);
  ASSERT_TRUE(m.ok());
  for (const auto rel :
       {PoseRelation::kTranslation, PoseRelation::kRotationAngleDeg, PoseRelation::kFull}) {
    for (const bool all_pairs : {false, true}) {
      PoseErrorOptions config;
      config.relation = rel;
      config.all_pairs = all_pairs;
      config.delta = 5;
      auto r = strata::ingest::ComputeRpe(*m, config);
      ASSERT_TRUE(r.ok()) << r.error().message;
      EXPECT_EQ(r->stats.n, all_pairs ? 195u : 39u);
      EXPECT_LT(r->stats.max, 1e-9);
      config.delta_unit = DeltaUnit::kMetres;
      config.delta = 1.0;
      r = strata::ingest::ComputeRpe(*m, config);
      ASSERT_TRUE(r.ok()) << r.error().message;
      EXPECT_GT(r->stats.n, 5u);
      EXPECT_LT(r->stats.max, 1e-9);
    }
  }
  // A drift does show: a scale error of the estimate's motion.
  auto drift = ref;
  for (auto& T : drift.T_map_body) T.translation() *= 1.1;
  const auto md = strata::ingest::Associate(ref, drift);
  ASSERT_TRUE(md.ok());
  const auto r = strata::ingest::ComputeRpe(*md, PoseErrorOptions{});
  ASSERT_TRUE(r.ok());
  EXPECT_GT(r->stats.mean, 1e-3);
}

TEST(Evaluation, RpePairsByPathAreEvos) {
  // Straight line, 0.5 m steps: consecutive pairs every 2 m of path start at the first pose
  // whose accumulated path reaches 2 m (index 4), as evo's filter_pairs_by_path.
  EvalTrajectory tr;
  for (int k = 0; k < 21; ++k) {
    tr.t_s.push_back(k);
    tr.T_map_body.push_back(Pose({0.5 * k, 0, 0}, Eigen::Quaterniond::Identity()));
  }
  const auto m = strata::ingest::Associate(tr, tr);
  ASSERT_TRUE(m.ok());
  PoseErrorOptions config;
  config.delta_unit = DeltaUnit::kMetres;
  config.delta = 2.0;
  auto r = strata::ingest::ComputeRpe(*m, config);
  ASSERT_TRUE(r.ok());
  EXPECT_EQ(r->stats.n, 4u);  // ids 4, 8, 12, 16, 20
  config.all_pairs = true;
  r = strata::ingest::ComputeRpe(*m, config);
  ASSERT_TRUE(r.ok());
  EXPECT_EQ(r->stats.n, 17u);  // starts 0..16
  config.delta = 50.0;
  EXPECT_FALSE(strata::ingest::ComputeRpe(*m, config).ok());
}

TEST(Evaluation, AssociationTakesTheNearestTimeWithinMaxDiff) {
  EvalTrajectory ref, est;
  for (int k = 0; k < 10; ++k) {
    ref.t_s.push_back(0.1 * k);
    ref.T_map_body.push_back(Pose({double(k), 0, 0}, Eigen::Quaterniond::Identity()));
  }
  for (const double t : {0.104, 0.196, 0.25, 0.5 + 0.011, 0.9}) {
    est.t_s.push_back(t);
    est.T_map_body.push_back(Eigen::Isometry3d::Identity());
  }
  auto m = strata::ingest::Associate(ref, est, 0.01);
  ASSERT_TRUE(m.ok());
  ASSERT_EQ(m->size(), 3u);  // 0.25 and 0.511 have no reference within 10 ms
  EXPECT_EQ(m->T_ref[0].translation().x(), 1.0);
  EXPECT_EQ(m->T_ref[1].translation().x(), 2.0);
  EXPECT_EQ(m->T_ref[2].translation().x(), 9.0);
  // The shorter trajectory is the one matched; here the reference.
  m = strata::ingest::Associate(est, ref, 0.06);
  ASSERT_TRUE(m.ok());
  EXPECT_EQ(m->size(), 5u);
  m = strata::ingest::Associate(ref, est, 0.001);
  ASSERT_TRUE(m.ok());
  EXPECT_EQ(m->size(), 1u);
  for (double& t : est.t_s) t += 100;
  EXPECT_FALSE(strata::ingest::Associate(ref, est, 0.01).ok());
}

TEST(Evaluation, StatisticsAreNumpys) {
  const auto s = strata::ingest::ComputeStats({4, 1, 3, 2});
  EXPECT_EQ(s.n, 4u);
  EXPECT_DOUBLE_EQ(s.mean, 2.5);
  EXPECT_DOUBLE_EQ(s.median, 2.5);
  EXPECT_DOUBLE_EQ(s.std, std::sqrt(1.25));
  EXPECT_DOUBLE_EQ(s.rmse, std::sqrt(7.5));
  EXPECT_DOUBLE_EQ(s.sse, 30);
  EXPECT_EQ(s.min, 1);
  EXPECT_EQ(s.max, 4);
  EXPECT_DOUBLE_EQ(strata::ingest::ComputeStats({5, 1, 3}).median, 3);
}

TEST(Evaluation, KittiIsReadByIndexAndBadLinesNameTheLine) {
  const auto dir =
      std::filesystem::temp_directory_path() / ("strata-eval-" + std::to_string(getpid()));
  std::filesystem::create_directories(dir);
  const std::string good = (dir / "good.txt").string(), bad = (dir / "bad.txt").string();
  std::ofstream(good) << "1 0 0 0 0 1 0 0 0 0 1 0\n\n1 0 0 1.5 0 1 0 2 0 0 1 3\n";
  std::ofstream(bad) << "1 0 0 0 0 1 0 0 0 0 1 0\n1 0 0 0 0 1 0 0 0 0 1\n";
  const auto tr = strata::ingest::ReadKitti(good);
  ASSERT_TRUE(tr.ok()) << tr.error().message;
  ASSERT_EQ(tr->T_map_body.size(), 2u);
  EXPECT_FALSE(tr->has_times());
  EXPECT_EQ(tr->T_map_body[1].translation(), Eigen::Vector3d(1.5, 2, 3));
  const auto b = strata::ingest::ReadKitti(bad);
  ASSERT_FALSE(b.ok());
  EXPECT_NE(b.error().message.find(bad + ":2"), std::string::npos) << b.error().message;
  const auto m = strata::ingest::Associate(*tr, *tr);
  ASSERT_TRUE(m.ok());
  EXPECT_EQ(m->size(), 2u);
  EvalTrajectory one = *tr;
  one.T_map_body.pop_back();
  EXPECT_FALSE(strata::ingest::Associate(*tr, one).ok());
  EXPECT_FALSE(strata::ingest::Associate(*tr, Wiggle()).ok());
  std::filesystem::remove_all(dir);
}

}  // namespace
