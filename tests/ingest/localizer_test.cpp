// Localization against truth on analytic synthetic logs: bias convergence, dead reckoning
// with a perfect DVL, the chi-square gate. (The simulator's hrov mission is in
// localizer_mission_test.cpp.)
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

}  // namespace
}  // namespace strata::ingest
