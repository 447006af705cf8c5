// Localization against truth on the simulator's hrov mission: accuracy against raw USBL, a
// USBL outage, out-of-order records, sound-speed compensated ranges, injected outliers.
// (The analytic synthetic logs are in localizer_test.cpp.)
#include <gtest/gtest.h>
#include <unistd.h>

#include <cmath>
#include <filesystem>
#include <random>
#include <vector>

#include "strata/ingest/localizer.h"
#include "strata/ingest/log_reader.h"
#include "strata/ingest/log_writer.h"
#include "strata/mapping/frames.h"
#include "strata/mapping/site_frame.h"
#include "strata/sim/config.h"
#include "strata/sim/simulator.h"

namespace strata::ingest {
namespace {

namespace fs = std::filesystem;
using Eigen::Quaterniond;
using Eigen::Vector3d;

fs::path TempDir(const std::string& name) {
  const fs::path d =
      fs::temp_directory_path() / ("strata-loc-hrov-" + std::to_string(getpid())) / name;
  fs::create_directories(d);
  return d;
}

struct Truth {
  PoseTrajectory traj;
  double outage0 = 0, outage1 = 0;
};

class HrovMission : public ::testing::Test {
 protected:
  static void SetUpTestSuite() {
    for (const auto& [name, outage] : {std::pair{"hrov", 0.0}, std::pair{"hrov-outage", 60.0}}) {
      sim::SimOptions c;
      ASSERT_TRUE(sim::ScenarioConfig("hrov", c));
      c.duration_s = 240;
      c.usbl_outage_s = outage;
      c.mbes.beams = 16;  // the pings are not used here
      const fs::path dir = TempDir(name);
      ASSERT_TRUE(sim::Simulate(c, dir.string(), "").ok());
    }
  }
  static fs::path Log(const std::string& name) { return TempDir(name) / "survey.slog"; }
  static PoseTrajectory TruthOf(const std::string& name) {
    auto t = PoseTrajectory::ReadTum((TempDir(name) / "truth/trajectory.tum").string());
    EXPECT_TRUE(t.ok());
    return *t;
  }
  struct Errors {
    double rms_m = 0, depth_rms_m = 0;
  };
  static Errors Ape(const LocalizationResult& r, const PoseTrajectory& truth, double t0,
                    double t1) {
    double s = 0, sz = 0;
    int n = 0;
    for (size_t i = 0; i < truth.size(); ++i) {
      const double t = truth.times()[i];
      PoseWithCov p;
      if (t < t0 || t > t1 || !r.At(t, p)) continue;
      const Vector3d e = p.pose.p_map - truth.poses()[i].p_map;
      s += e.squaredNorm();
      sz += e.z() * e.z();
      ++n;
    }
    EXPECT_GT(n, 100);
    return {std::sqrt(s / n), std::sqrt(sz / n)};
  }
};

/// RMS error of the raw USBL fixes (transponder position) against the truth.
double RawUsblRms(const fs::path& log, const PoseTrajectory& truth) {
  auto reader = LogReader::Open(log.string());
  EXPECT_TRUE(reader.ok());
  const auto& h = (*reader)->header();
  const mapping::SiteFrame site(
      {h.site().origin().lat_deg(), h.site().origin().lon_deg(), h.site().origin().height_m()});
  Vector3d lever = Vector3d::Zero();
  for (const auto& e : h.extrinsics())
    if (e.sensor() == "usbl")
      lever = {e.t_body_sensor_m().x(), e.t_body_sensor_m().y(), e.t_body_sensor_m().z()};
  proto::LogRecord r;
  double s = 0;
  int n = 0;
  while (*(*reader)->Next(r)) {
    if (!r.has_usbl()) continue;
    const auto& u = r.usbl();
    const auto& g = u.reference_geodetic();
    const Vector3d ref = site.ToEnu({g.lat_deg(), g.lon_deg(), g.height_m()});
    const Quaterniond q(u.q_ned_transceiver().w(), u.q_ned_transceiver().x(),
                        u.q_ned_transceiver().y(), u.q_ned_transceiver().z());
    const Vector3d rel(u.p_transceiver_target_m().x(), u.p_transceiver_target_m().y(),
                       u.p_transceiver_target_m().z());
    const Vector3d fix = ref + mapping::NedToEnu(Vector3d(q * rel));
    const auto pose = truth.At(r.t());
    if (!pose) continue;
    s += (fix - (pose->p_map + pose->q_map_body * lever)).squaredNorm();
    ++n;
  }
  EXPECT_GT(n, 50);
  return std::sqrt(s / n);
}

TEST_F(HrovMission, FusedTrajectoryIsThreeTimesBetterThanRawUsbl) {
  const auto truth = TruthOf("hrov");
  const auto r = LocalizeLog(Log("hrov").string());
  ASSERT_TRUE(r.ok()) << r.error().message;
  const double raw = RawUsblRms(Log("hrov"), truth);
  const Errors e = Ape(*r, truth, 0, 1e18);
  RecordProperty("raw_usbl_rms_m", std::to_string(raw));
  RecordProperty("fused_rms_m", std::to_string(e.rms_m));
  EXPECT_LT(e.rms_m, 0.3);
  EXPECT_LT(e.rms_m, raw / 3) << "raw USBL RMS " << raw;
  EXPECT_LT(e.depth_rms_m, 0.05);
  // Every aid took part, and the gate refused some (the simulator injects outliers).
  for (const char* s : {"usbl", "dvl", "pressure", "imu.mag"}) {
    EXPECT_GT(r->report.sensors.at(s).accepted, 10u) << s;
  }
  EXPECT_GT(r->report.sensors.at("usbl").rejected, 0u);
  EXPECT_EQ(r->report.heading_source, "magnetometer");
  // The hard iron the simulator applies, (0.6, -0.48, 0.64) normalized x 5 uT, in x and y.
  EXPECT_NEAR(r->report.hard_iron_ut.x(), 3.0, 0.3);
  EXPECT_NEAR(r->report.hard_iron_ut.y(), -2.4, 0.3);
  // Consistency: the position error against the reported covariance (NEES, expected 3).
  double nees = 0;
  int n = 0;
  for (size_t i = 0; i < truth.size(); i += 10) {
    PoseWithCov p;
    if (!r->At(truth.times()[i], p)) continue;
    const Vector3d e = p.pose.p_map - truth.poses()[i].p_map;
    nees += e.dot(p.cov.topLeftCorner<3, 3>().ldlt().solve(e));
    ++n;
  }
  nees /= n;
  RecordProperty("position_nees", std::to_string(nees));
  EXPECT_GT(nees, 1.0);
  EXPECT_LT(nees, 9.0);
  // And the filter's NIS near its dof for the position aid.
  const SensorReport& u = r->report.sensors.at("usbl");
  EXPECT_GT(u.nis_mean, 0.5 * u.dof);
  EXPECT_LT(u.nis_mean, 2.0 * u.dof);
}

TEST_F(HrovMission, UsblOutageDriftIsUnderOnePercentOfDistance) {
  const auto truth = TruthOf("hrov-outage");
  LocalizerOptions o;
  o.smooth = false;  // what dead reckoning alone achieves
  const auto r = LocalizeLog(Log("hrov-outage").string(), o);
  ASSERT_TRUE(r.ok()) << r.error().message;
  // The outage: the longest gap of accepted USBL fixes.
  double g0 = 0, g1 = 0;
  for (const auto& [a, b] : r->report.sensors.at("usbl").gaps)
    if (b - a > g1 - g0) g0 = a, g1 = b;
  ASSERT_GT(g1 - g0, 59.0);
  auto err = [&](double t) {
    PoseWithCov p;
    EXPECT_TRUE(r->At(t, p));
    return (p.pose.p_map - truth.At(t)->p_map).norm();
  };
  const double e0 = err(g0);
  double drift = 0, dist = 0;
  Vector3d last = truth.At(g0)->p_map;
  for (double t = g0; t < g1; t += 0.1) {
    drift = std::max(drift, err(t) - e0);
    const Vector3d p = truth.At(t)->p_map;
    dist += (p - last).norm();
    last = p;
  }
  RecordProperty("outage_drift_m", std::to_string(drift));
  EXPECT_LT(drift, 0.01 * dist) << "drift " << drift << " m over " << dist << " m";
}

/// Copies a log, passing each record through `edit` (which may hold records back: it
/// returns the records to write now).
template <class Edit>
void RewriteLog(const fs::path& in, const fs::path& out, Edit edit) {
  auto reader = LogReader::Open(in.string());
  ASSERT_TRUE(reader.ok());
  auto w = LogWriter::Open(out.string(), (*reader)->header());
  ASSERT_TRUE(w.ok());
  proto::LogRecord r;
  while (*(*reader)->Next(r)) {
    for (const proto::LogRecord& x : edit(r)) ASSERT_TRUE((*w)->Write(x).ok());
  }
  for (const proto::LogRecord& x : edit(proto::LogRecord())) ASSERT_TRUE((*w)->Write(x).ok());
  ASSERT_TRUE((*w)->Close().ok());
}

double MaxDifference(const LocalizationResult& a, const LocalizationResult& b) {
  double worst = 0;
  for (double t = a.nodes.front().t; t < a.nodes.back().t; t += 0.5) {
    PoseWithCov pa, pb;
    if (!a.At(t, pa) || !b.At(t, pb)) continue;
    worst = std::max(worst, (pa.pose.p_map - pb.pose.p_map).norm());
  }
  return worst;
}

TEST_F(HrovMission, OutOfOrderRecordsGiveTheSameTrajectory) {
  // Every DVL and USBL record arrives 0.3 s late (after the IMU records that follow it),
  // as when instruments log through separate buffers.
  const fs::path out = TempDir("hrov") / "late.slog";
  std::vector<proto::LogRecord> held;
  RewriteLog(Log("hrov"), out, [&](const proto::LogRecord& r) {
    std::vector<proto::LogRecord> now;
    const bool end = !r.has_t();
    for (auto it = held.begin(); it != held.end();) {
      if (end || r.t() >= it->t() + 0.3) {
        now.push_back(*it);
        it = held.erase(it);
      } else {
        ++it;
      }
    }
    if (!end && (r.has_dvl() || r.has_usbl())) {
      held.push_back(r);
    } else if (!end) {
      now.push_back(r);
    }
    return now;
  });
  const auto clean = LocalizeLog(Log("hrov").string());
  const auto late = LocalizeLog(out.string());
  ASSERT_TRUE(clean.ok() && late.ok());
  EXPECT_GT(late->report.out_of_order, 1000u);
  EXPECT_EQ(late->report.sensors.at("usbl").accepted, clean->report.sensors.at("usbl").accepted);
  EXPECT_LT(MaxDifference(*clean, *late), 1e-6);
}

TEST_F(HrovMission, UsblRangesAreCompensatedForSoundSpeed) {
  // The USBL system assumed a sound speed 2 % too fast: its ranges are 2 % long. The log's
  // profile is right, so the localizer scales them back.
  const fs::path out = TempDir("hrov") / "fast.slog";
  RewriteLog(Log("hrov"), out, [&](const proto::LogRecord& r) {
    if (!r.has_t()) return std::vector<proto::LogRecord>{};
    proto::LogRecord x = r;
    if (x.has_usbl()) {
      auto* u = x.mutable_usbl();
      u->set_sound_speed_mps(u->sound_speed_mps() * 1.02);
      auto* p = u->mutable_p_transceiver_target_m();
      p->set_x(p->x() * 1.02);
      p->set_y(p->y() * 1.02);
      p->set_z(p->z() * 1.02);
    }
    return std::vector<proto::LogRecord>{x};
  });
  const auto truth = TruthOf("hrov");
  const auto clean = LocalizeLog(Log("hrov").string());
  const auto fast = LocalizeLog(out.string());
  ASSERT_TRUE(clean.ok() && fast.ok());
  EXPECT_LT(MaxDifference(*clean, *fast), 0.02);
  EXPECT_LT(Ape(*fast, truth, 0, 1e18).rms_m, 0.1);
}

TEST_F(HrovMission, InjectedTenMetreUsblOutliersDoNotMoveTheEstimate) {
  // Copy the log with every 8th USBL fix thrown 10 m in a random direction.
  auto reader = LogReader::Open(Log("hrov").string());
  ASSERT_TRUE(reader.ok());
  const fs::path out = TempDir("hrov") / "outliers.slog";
  auto w = LogWriter::Open(out.string(), (*reader)->header());
  ASSERT_TRUE(w.ok());
  std::mt19937_64 rng(3);
  std::normal_distribution<double> n(0, 1);
  proto::LogRecord r;
  int usbl = 0, injected = 0;
  while (*(*reader)->Next(r)) {
    if (r.has_usbl() && ++usbl % 8 == 0) {
      const Vector3d d = Vector3d(n(rng), n(rng), n(rng)).normalized() * 10.0;
      auto* p = r.mutable_usbl()->mutable_p_transceiver_target_m();
      p->set_x(p->x() + d.x());
      p->set_y(p->y() + d.y());
      p->set_z(p->z() + d.z());
      ++injected;
    }
    ASSERT_TRUE((*w)->Write(r).ok());
  }
  ASSERT_TRUE((*w)->Close().ok());
  for (bool smooth : {false, true}) {
    LocalizerOptions o;
    o.smooth = smooth;
    const auto clean = LocalizeLog(Log("hrov").string(), o);
    const auto dirty = LocalizeLog(out.string(), o);
    ASSERT_TRUE(clean.ok() && dirty.ok());
    EXPECT_GE(dirty->report.sensors.at("usbl").rejected,
              clean->report.sensors.at("usbl").rejected + injected - 2);
    double worst = 0;
    for (double t = clean->nodes.front().t; t < clean->nodes.back().t; t += 0.5) {
      PoseWithCov a, b;
      if (!clean->At(t, a) || !dirty->At(t, b)) continue;
      worst = std::max(worst, (a.pose.p_map - b.pose.p_map).norm());
    }
    EXPECT_LT(worst, 0.1) << (smooth ? "smoothed" : "filtered") << ", " << injected << " outliers";
  }
}

}  // namespace
}  // namespace strata::ingest
