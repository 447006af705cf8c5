// Localization against truth: analytic synthetic logs (bias convergence, dead reckoning
// with a perfect DVL, the chi-square gate) and the simulator's hrov mission (accuracy
// against raw USBL, a USBL outage, injected outliers).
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

constexpr double kG = 9.80;
constexpr double kT0 = 1.7e9;
const mapping::Geodetic kOrigin{40.7, -8.1, 52.0};

fs::path TempDir(const std::string& name) {
  const fs::path d = fs::temp_directory_path() / ("strata-loc-" + std::to_string(getpid())) / name;
  fs::create_directories(d);
  return d;
}

void Set(proto::Vector3* v, const Vector3d& x) {
  v->set_x(x.x());
  v->set_y(x.y());
  v->set_z(x.z());
}

void Diag(proto::Covariance3* c, double sigma) {
  for (int i = 0; i < 9; ++i) c->add_m(i % 4 == 0 ? sigma * sigma : 0.0);
}

proto::LogHeader Header() {
  proto::LogHeader h;
  h.set_vehicle_type("test");
  h.set_start_time_s(kT0);
  h.mutable_site()->mutable_origin()->set_lat_deg(kOrigin.lat_deg);
  h.mutable_site()->mutable_origin()->set_lon_deg(kOrigin.lon_deg);
  h.mutable_site()->mutable_origin()->set_height_m(kOrigin.height_m);
  for (const char* s : {"imu", "gnss", "dvl", "pressure", "usbl"}) {
    auto* e = h.add_extrinsics();
    e->set_sensor(s);
    e->mutable_q_body_sensor()->set_w(1);
  }
  return h;
}

void Geo(proto::Geodetic* g, const mapping::SiteFrame& site, const Vector3d& p_ned) {
  const mapping::Geodetic x = site.ToGeodetic(mapping::NedToEnu(p_ned));
  g->set_lat_deg(x.lat_deg);
  g->set_lon_deg(x.lon_deg);
  g->set_height_m(x.height_m);
}

// A vehicle at rest at the origin, level, heading 30 deg, with IMU biases; GNSS fixes
// (exact, declared sigma 2 cm) and dual-antenna heading at 5 Hz. Optional outliers: a
// fix `outlier_sigmas` declared sigmas north of the truth at 200 s and 250 s.
struct StillRun {
  Vector3d gyro_bias{1.7e-4, -3.5e-4, 2.6e-4};  // 0.01, -0.02, 0.015 deg/s
  Vector3d accel_bias{0.0, 0.0, 0.004};
  double outlier_a = 0, outlier_b = 0;
  std::string Write(const fs::path& path) const {
    const mapping::SiteFrame site(kOrigin);
    auto w = LogWriter::Open(path.string(), Header());
    EXPECT_TRUE(w.ok());
    std::mt19937_64 rng(7);
    std::normal_distribution<double> n(0, 1);
    const Quaterniond q = mapping::QuatFromRollPitchYaw(0, 0, 30 * M_PI / 180);
    proto::LogRecord r;
    for (int k = 0; k <= 300 * 100; ++k) {
      const double t = kT0 + k * 0.01;
      r.Clear();
      r.set_t(t);
      r.set_source("imu");
      const Vector3d f = q.conjugate() * Vector3d(0, 0, -kG) + accel_bias;
      Set(r.mutable_imu()->mutable_angular_rate_radps(),
          gyro_bias + 2e-5 * Vector3d(n(rng), n(rng), n(rng)));
      Set(r.mutable_imu()->mutable_specific_force_mps2(),
          f + 1e-3 * Vector3d(n(rng), n(rng), n(rng)));
      EXPECT_TRUE((*w)->Write(r).ok());
      if (k % 20 == 0) {
        r.Clear();
        r.set_t(t);
        r.set_source("gnss");
        Vector3d p = Vector3d::Zero();
        if (k == 200 * 100) p.x() += outlier_a * 0.02;
        if (k == 250 * 100) p.x() += outlier_b * 0.02;
        Geo(r.mutable_gnss()->mutable_position(), site, p);
        r.mutable_gnss()->set_fix(proto::Gnss::RTK_FIXED);
        Diag(r.mutable_gnss()->mutable_cov_enu_m2(), 0.02);
        r.mutable_gnss()->set_heading_rad(30 * M_PI / 180);
        r.mutable_gnss()->set_heading_sigma_rad(0.2 * M_PI / 180);
        EXPECT_TRUE((*w)->Write(r).ok());
      }
    }
    EXPECT_TRUE((*w)->Close().ok());
    return path.string();
  }
};

LocalizerOptions TestOptions() {
  LocalizerOptions o;
  o.gravity_mps2 = kG;
  return o;
}

TEST(Localizer, StationaryVehicleConvergesToTheTrueBias) {
  StillRun run;
  const auto r = LocalizeLog(run.Write(TempDir("still") / "still.slog"), TestOptions());
  ASSERT_TRUE(r.ok()) << r.error().message;
  const LocalizerReport& rep = r->report;
  EXPECT_EQ(rep.heading_source, "gnss");
  // Gyro bias: all three axes (gravity observes roll/pitch drift, GNSS heading the yaw).
  for (int i = 0; i < 3; ++i) {
    EXPECT_NEAR(rep.gyro_bias_radps(i), run.gyro_bias(i), 1e-5) << "gyro axis " << i;
  }
  // Accelerometer bias along gravity (the horizontal ones are inseparable from tilt at rest).
  EXPECT_NEAR(rep.accel_bias_mps2.z(), run.accel_bias.z(), 2e-4);
  // And the pose stays at the origin.
  PoseWithCov p;
  ASSERT_TRUE(r->At(kT0 + 290, p));
  EXPECT_LT(p.pose.p_map.norm(), 0.01);
  EXPECT_GT(p.cov(0, 0), 0);
}

TEST(Localizer, GateRejectsATenSigmaOutlierAndAcceptsAOneSigmaFix) {
  StillRun run;
  run.outlier_a = 10;
  run.outlier_b = 1;
  const auto r = LocalizeLog(run.Write(TempDir("gate") / "gate.slog"), TestOptions());
  ASSERT_TRUE(r.ok()) << r.error().message;
  const SensorReport& g = r->report.sensors.at("gnss");
  EXPECT_EQ(g.rejected, 1u);
  EXPECT_EQ(g.accepted + g.rejected, g.records);
  EXPECT_EQ(g.dof, 3);
  // The refused fix did not move the estimate.
  PoseWithCov p;
  ASSERT_TRUE(r->At(kT0 + 200, p));
  EXPECT_LT(p.pose.p_map.norm(), 0.01);
}

// Dead reckoning: a vehicle 10 m down going east at a constant 1 m/s, noiseless IMU,
// magnetometer (known declination, no hard iron), a perfect DVL rotated 45 deg with a lever
// arm, pressure, and exact USBL fixes only for the first 5 s.
TEST(Localizer, ConstantVelocityWithAPerfectDvlReproducesTheTruth) {
  const mapping::SiteFrame site(kOrigin);
  const fs::path path = TempDir("cv") / "cv.slog";
  proto::LogHeader h = Header();
  for (auto& e : *h.mutable_extrinsics()) {
    if (e.sensor() != "dvl") continue;
    Set(e.mutable_t_body_sensor_m(), Vector3d(-0.3, 0.1, 0.4));
    const Quaterniond q(Eigen::AngleAxisd(M_PI / 4, Vector3d::UnitZ()));
    e.mutable_q_body_sensor()->set_x(q.x());
    e.mutable_q_body_sensor()->set_y(q.y());
    e.mutable_q_body_sensor()->set_z(q.z());
    e.mutable_q_body_sensor()->set_w(q.w());
  }
  (*h.mutable_metadata())["magnetic_declination_deg"] = "-1.5";
  const Quaterniond q_dvl(Eigen::AngleAxisd(M_PI / 4, Vector3d::UnitZ()));
  const Vector3d t_dvl(-0.3, 0.1, 0.4);
  const double dec = -1.5 * M_PI / 180, inc = 55 * M_PI / 180;
  const Vector3d m_ned =
      44 * Vector3d(std::cos(inc) * std::cos(dec), std::cos(inc) * std::sin(dec), std::sin(inc));
  const Quaterniond q = mapping::QuatFromRollPitchYaw(0, 0, M_PI / 2);  // east
  const Vector3d v_ned(0, 1, 0), p0(5, -20, 10);
  auto w = LogWriter::Open(path.string(), h);
  ASSERT_TRUE(w.ok());
  proto::LogRecord r;
  auto put = [&](double t, const char* src) {
    r.set_t(t);
    r.set_source(src);
    ASSERT_TRUE((*w)->Write(r).ok());
    r.Clear();
  };
  for (int k = 0; k <= 120 * 200; ++k) {
    const double tau = k / 200.0, t = kT0 + tau;
    const Vector3d p = p0 + v_ned * tau;
    Set(r.mutable_imu()->mutable_angular_rate_radps(), Vector3d::Zero());
    Set(r.mutable_imu()->mutable_specific_force_mps2(), q.conjugate() * Vector3d(0, 0, -kG));
    if (k % 10 == 0) Set(r.mutable_imu()->mutable_magnetic_field_ut(), q.conjugate() * m_ned);
    put(t, "imu");
    if (k % 40 == 3) {
      Set(r.mutable_dvl()->mutable_v_dvl_mps(), q_dvl.conjugate() * (q.conjugate() * v_ned));
      Diag(r.mutable_dvl()->mutable_velocity_cov_m2ps2(), 0.001);
      r.mutable_dvl()->set_valid(true);
      r.mutable_dvl()->set_track(proto::Dvl::BOTTOM);
      put(t, "dvl");
    }
    if (k % 20 == 1) {
      r.mutable_pressure()->set_pressure_pa(101325 + 1000 * kG * p.z());
      put(t, "pressure");
    }
    if (k % 200 == 7 && tau < 5) {
      Geo(r.mutable_usbl()->mutable_target_geodetic(), site, p);
      Diag(r.mutable_usbl()->mutable_cov_m2(), 0.01);
      put(t, "usbl");
    }
  }
  ASSERT_TRUE((*w)->Close().ok());
  LocalizerOptions o = TestOptions();
  o.align_s = 0;  // moving from the start: no zero-velocity updates
  o.usbl_sigma_floor_m = 0.005;
  o.water_density_kgpm3 = 1000;
  const auto res = LocalizeLog(path.string(), o);
  ASSERT_TRUE(res.ok()) << res.error().message;
  EXPECT_EQ(res->report.heading_source, "magnetometer");
  double worst = 0;
  for (double tau = 1; tau <= 119; tau += 0.5) {
    PoseWithCov pc;
    ASSERT_TRUE(res->At(kT0 + tau, pc));
    const Vector3d truth = mapping::NedToEnu(Vector3d(p0 + v_ned * tau));
    worst = std::max(worst, (pc.pose.p_map - truth).norm());
    EXPECT_LT(pc.pose.q_map_body.angularDistance(mapping::NedToEnu(q)), 1e-3);
  }
  EXPECT_LT(worst, 0.02) << "worst position error over 2 minutes of dead reckoning";
}

// ---------------------------------------------------------------- the hrov mission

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
