// The simulator's logs against its own truth: determinism, sensor records vs trajectory,
// excavated volume vs terrains, rates.
#include <gdal_priv.h>
#include <gtest/gtest.h>
#include <unistd.h>

#include <filesystem>
#include <fstream>
#include <map>
#include <nlohmann/json.hpp>
#include <sstream>

#include "strata/ingest/log_reader.h"
#include "strata/ingest/log_summary.h"
#include "strata/mapping/frames.h"
#include "strata/mapping/site_frame.h"
#include "strata/sim/simulator.h"
#include "strata/sim/truth_io.h"

namespace strata::sim {
namespace {

namespace fs = std::filesystem;

struct TumPose {
  Eigen::Vector3d p;
  Eigen::Quaterniond q;
};

std::map<long long, TumPose> ReadTum(const fs::path& path) {  // keyed by time in ms
  std::map<long long, TumPose> out;
  std::ifstream in(path);
  double t, x, y, z, qx, qy, qz, qw;
  while (in >> t >> x >> y >> z >> qx >> qy >> qz >> qw) {
    out[std::llround(t * 1000)] = {{x, y, z}, Eigen::Quaterniond(qw, qx, qy, qz)};
  }
  return out;
}

/// Truth at time t: linear interpolation between the 100 Hz samples (error ~1e-5 m here).
TumPose TruthAt(const std::map<long long, TumPose>& truth, double t) {
  const long long ms = std::llround(t * 1000);
  const long long a = ms - ((ms % 10) + 10) % 10;
  const auto& A = truth.at(a);
  if (a == ms) return A;
  const auto& B = truth.at(a + 10);
  const double f = double(ms - a) / 10.0;
  return {A.p + f * (B.p - A.p), A.q.slerp(f, B.q)};
}

std::string Slurp(const fs::path& p) {
  std::ifstream in(p, std::ios::binary);
  return {std::istreambuf_iterator<char>(in), {}};
}

class SimRun : public ::testing::Test {
 protected:
  static fs::path Dir(const std::string& name) {
    return fs::temp_directory_path() / ("strata-sim-" + std::to_string(getpid())) / name;
  }
  static void TearDownTestSuite() {
    fs::remove_all(fs::temp_directory_path() / ("strata-sim-" + std::to_string(getpid())));
  }
  static SimSummary Run(const std::string& scenario, const std::string& name, double duration,
                        bool noiseless, uint64_t seed = 1) {
    SimOptions c;
    EXPECT_TRUE(ScenarioConfig(scenario, c));
    c.duration_s = duration;
    c.noiseless = noiseless;
    c.seed = seed;
    auto r = Simulate(c, Dir(name).string());
    EXPECT_TRUE(r.ok()) << r.error().message;
    return r.ok() ? *r : SimSummary{};
  }
};

TEST_F(SimRun, SameSeedSameBytes) {
  Run("small", "det-a", 15, false, 5);
  Run("small", "det-b", 15, false, 5);
  Run("small", "det-c", 15, false, 6);
  EXPECT_EQ(Slurp(Dir("det-a") / "survey.slog"), Slurp(Dir("det-b") / "survey.slog"));
  EXPECT_EQ(Slurp(Dir("det-a") / "truth/trajectory.tum"),
            Slurp(Dir("det-b") / "truth/trajectory.tum"));
  EXPECT_EQ(Slurp(Dir("det-a") / "truth/terrain.tif"), Slurp(Dir("det-b") / "truth/terrain.tif"));
  EXPECT_NE(Slurp(Dir("det-a") / "survey.slog"), Slurp(Dir("det-c") / "survey.slog"));
}

TEST_F(SimRun, NoiselessImuIntegratesToTheTruthTrajectory) {
  Run("small", "imu", 60, true);
  const auto truth = ReadTum(Dir("imu") / "truth/trajectory.tum");
  auto reader = ingest::LogReader::Open((Dir("imu") / "survey.slog").string());
  ASSERT_TRUE(reader.ok());
  // Strapdown integration in map ENU (trapezoidal), from the true initial state.
  const double g = 9.80;
  proto::LogRecord r;
  bool started = false;
  double t_prev = 0;
  Eigen::Vector3d p, v;
  Eigen::Quaterniond q;
  double max_err_m = 0, max_att_rad = 0;
  int checked = 0;
  while (*(*reader)->Next(r)) {
    if (!r.has_imu()) continue;
    const auto& m = r.imu();
    const Eigen::Vector3d f(m.specific_force_mps2().x(), m.specific_force_mps2().y(),
                            m.specific_force_mps2().z());
    const Eigen::Vector3d w(m.angular_rate_radps().x(), m.angular_rate_radps().y(),
                            m.angular_rate_radps().z());
    const long long key = std::llround(r.t() * 1000);
    if (!started) {
      // Initial state from the truth: pose at t0, velocity by a second-order one-sided
      // difference (-3 p0 + 4 p1 - p2) / 2h.
      const auto& a = truth.at(key);
      p = a.p;
      q = a.q;
      v = (-3 * a.p + 4 * truth.at(key + 10).p - truth.at(key + 20).p) / 0.02;
      started = true;
    } else {
      // The IMU reports mean rate and specific force over the interval since the last
      // sample (delta-angle, delta-velocity), so: rotate by w dt, then add (R_mid f + g) dt.
      // (The nominal interval: differences of UTC stamps near 1.7e9 s are quantized to
      // 2.4e-7 s, a 5e-5 relative error of the 5 ms step.)
      const double dt = std::round((r.t() - t_prev) * 200.0) / 200.0;
      const double angle = w.norm() * dt;
      const Eigen::Quaterniond q_next =
          angle > 0
              ? (q * Eigen::Quaterniond(Eigen::AngleAxisd(angle, w.normalized()))).normalized()
              : q;
      const Eigen::Quaterniond q_mid = q.slerp(0.5, q_next);
      const Eigen::Vector3d v_next = v + (q_mid * f + Eigen::Vector3d(0, 0, -g)) * dt;
      p += 0.5 * (v + v_next) * dt;
      v = v_next;
      q = q_next;
      if (auto it = truth.find(key); it != truth.end()) {
        max_err_m = std::max(max_err_m, (it->second.p - p).norm());
        max_att_rad = std::max(max_att_rad, it->second.q.angularDistance(q));
        ++checked;
      }
    }
    t_prev = r.t();
  }
  EXPECT_GT(checked, 5000);
  std::printf("noiseless strapdown over 60 s: max position error %.4f m, attitude %.2e rad\n",
              max_err_m, max_att_rad);
  EXPECT_LT(max_err_m, 0.01) << "60 s of noiseless strapdown integration";
  EXPECT_LT(max_att_rad, 1e-4);
}

TEST_F(SimRun, NoiselessAidingSensorsAgreeWithTheTruth) {
  Run("hrov", "aid", 40, true);
  Run("small", "gnss", 20, true);
  std::ifstream js(Dir("aid") / "truth/site.json");
  const auto site = nlohmann::json::parse(js);
  const mapping::SiteFrame frame(
      {site["origin"]["lat_deg"], site["origin"]["lon_deg"], site["origin"]["h_m"]});
  auto mount = [&](const std::string& s) {
    const auto& m = site["extrinsics_true"][s];
    const auto& qq = m["q_body_sensor_xyzw"];
    return std::pair<Eigen::Vector3d, Eigen::Quaterniond>(
        Eigen::Vector3d(m["t_body_sensor_m"][0], m["t_body_sensor_m"][1], m["t_body_sensor_m"][2]),
        Eigen::Quaterniond(qq[3], qq[0], qq[1], qq[2]));
  };
  const auto truth = ReadTum(Dir("aid") / "truth/trajectory.tum");
  auto reader = ingest::LogReader::Open((Dir("aid") / "survey.slog").string());
  ASSERT_TRUE(reader.ok());
  proto::LogRecord r;
  int pressures = 0, usbls = 0, dvls = 0;
  const Eigen::Vector3d t_p = mount("pressure").first, t_u = mount("usbl").first;
  const Eigen::Quaterniond q_d = mount("dvl").second;
  const Eigen::Vector3d trx(site["usbl_transceiver"]["p_map_m"][0],
                            site["usbl_transceiver"]["p_map_m"][1],
                            site["usbl_transceiver"]["p_map_m"][2]);
  const double trx_heading = site["usbl_transceiver"]["heading_rad"];
  while (*(*reader)->Next(r)) {
    if (r.t() + 0.02 > truth.rbegin()->first / 1000.0) break;
    const TumPose T = TruthAt(truth, r.t());
    if (r.has_pressure()) {
      const double depth = -(T.p + T.q * t_p).z();
      EXPECT_NEAR((r.pressure().pressure_pa() - 101325.0) / (1000 * 9.80), depth, 1e-4);
      ++pressures;
    } else if (r.has_usbl()) {
      const auto& u = r.usbl().p_transceiver_target_m();
      const Eigen::Vector3d p_ned = Eigen::AngleAxisd(trx_heading, Eigen::Vector3d::UnitZ()) *
                                    Eigen::Vector3d(u.x(), u.y(), u.z());
      const Eigen::Vector3d target = trx + mapping::NedToEnu(p_ned);
      EXPECT_LT((target - (T.p + T.q * t_u)).norm(), 1e-4);
      ++usbls;
    } else if (r.has_dvl() && r.dvl().valid()) {
      // Velocity over ground in the DVL frame (the lever-arm term, < 0.01 m/s here, aside).
      const Eigen::Vector3d v_map =
          (TruthAt(truth, r.t() + 0.01).p - TruthAt(truth, r.t() - 0.01).p) / 0.02;
      const Eigen::Vector3d expected = q_d.conjugate() * (T.q.conjugate() * v_map);
      const auto& m = r.dvl().v_dvl_mps();
      EXPECT_LT((Eigen::Vector3d(m.x(), m.y(), m.z()) - expected).norm(), 0.01);
      EXPECT_GT(r.dvl().altitude_m(), 5.0);
      ++dvls;
    }
  }
  EXPECT_GT(pressures, 100);
  EXPECT_GE(usbls, 39);  // 1 Hz for 40 s, none lost when noiseless
  EXPECT_GT(dvls, 150);  // 5 Hz, bottom lock over the floor
  // GNSS: the antenna's geodetic position is the truth.
  std::ifstream js2(Dir("gnss") / "truth/site.json");
  const auto site2 = nlohmann::json::parse(js2);
  const auto& ant = site2["extrinsics_true"]["gnss"]["t_body_sensor_m"];
  const Eigen::Vector3d t_ant(ant[0], ant[1], ant[2]);
  const auto truth2 = ReadTum(Dir("gnss") / "truth/trajectory.tum");
  auto reader2 = ingest::LogReader::Open((Dir("gnss") / "survey.slog").string());
  ASSERT_TRUE(reader2.ok());
  int fixes = 0;
  while (*(*reader2)->Next(r)) {
    if (!r.has_gnss()) continue;
    const TumPose T = TruthAt(truth2, r.t());
    const auto& g = r.gnss().position();
    const Eigen::Vector3d p = frame.ToEnu({g.lat_deg(), g.lon_deg(), g.height_m()});
    EXPECT_LT((p - (T.p + T.q * t_ant)).norm(), 1e-4);
    ++fixes;
  }
  EXPECT_GT(fixes, 90);
}

TEST_F(SimRun, ExcavatedVolumeEqualsTheTerrainDifference) {
  const SimSummary s = Run("excavation", "dig", 30, false);
  ASSERT_EQ(s.logs.size(), 2u);
  std::ifstream js(Dir("dig") / "truth/site.json");
  const auto site = nlohmann::json::parse(js);
  const double volume = site["excavation"]["removed_volume_m3"];
  EXPECT_GT(volume, 100.0);  // a 2 m deep trench across the floor
  // On the local grids: exact.
  auto before = ReadTerrainLocal((Dir("dig") / "truth/terrain_local_before.tif").string());
  auto after = ReadTerrainLocal((Dir("dig") / "truth/terrain_local_after.tif").string());
  ASSERT_TRUE(before.ok() && after.ok());
  EXPECT_NEAR(before->RemovedVolume(*after), volume, 1e-6 * volume);
  // On the UTM GeoTIFFs (resampled, UTM scale factor ~0.9996): within 1 %.
  GDALAllRegister();
  auto read = [&](const char* name, double& cell) {
    GDALDataset* ds = GDALDataset::Open((Dir("dig") / "truth" / name).c_str(), GDAL_OF_RASTER);
    EXPECT_NE(ds, nullptr);
    double gt[6];
    ds->GetGeoTransform(gt);
    cell = gt[1];
    EXPECT_EQ(ds->GetSpatialRef()->GetUTMZone(), 29);
    std::vector<float> z(static_cast<size_t>(ds->GetRasterXSize()) * ds->GetRasterYSize());
    EXPECT_EQ(ds->GetRasterBand(1)->RasterIO(GF_Read, 0, 0, ds->GetRasterXSize(),
                                             ds->GetRasterYSize(), z.data(), ds->GetRasterXSize(),
                                             ds->GetRasterYSize(), GDT_Float32, 0, 0, nullptr),
              CE_None);
    GDALClose(ds);
    return z;
  };
  double cell = 0;
  const auto zb = read("terrain_before.tif", cell), za = read("terrain_after.tif", cell);
  ASSERT_EQ(zb.size(), za.size());
  double v = 0;
  for (size_t i = 0; i < zb.size(); ++i) {
    if (zb[i] > -9000 && za[i] > -9000) v += std::max(0.0f, zb[i] - za[i]);
  }
  EXPECT_NEAR(v * cell * cell, volume, 0.01 * volume);
}

TEST_F(SimRun, BaseSiteIsSurveyedAgainWithItsDigs) {
  Run("excavation", "base", 10, false);
  SimOptions c;
  ASSERT_TRUE(ScenarioConfig("small", c));
  c.duration_s = 10;
  c.origin_lat_deg = 10.0;  // ignored: the base's origin wins
  auto r = Simulate(c, Dir("again").string(), Dir("base").string());
  ASSERT_TRUE(r.ok()) << r.error().message;
  std::ifstream a(Dir("base") / "truth/site.json"), b(Dir("again") / "truth/site.json");
  const auto ja = nlohmann::json::parse(a), jb = nlohmann::json::parse(b);
  EXPECT_EQ(ja["origin"], jb["origin"]);
  EXPECT_GT(jb["surveys"][0]["start_time_s"].get<double>(), ja["end_time_s"].get<double>());
  // Of the base's site: its name in site.json and in the new survey's log header.
  EXPECT_EQ(ja["site_name"], "sim-excavation");
  EXPECT_EQ(jb["site_name"], "sim-excavation");
  auto reader = ingest::LogReader::Open((Dir("again") / "survey.slog").string());
  ASSERT_TRUE(reader.ok());
  EXPECT_EQ((*reader)->header().site().name(), "sim-excavation");
  // The new survey sees the trench: the terrain is the base's terrain after the dig.
  auto after = ReadTerrainLocal((Dir("base") / "truth/terrain_local_after.tif").string());
  auto again = ReadTerrainLocal((Dir("again") / "truth/terrain_local.tif").string());
  ASSERT_TRUE(after.ok() && again.ok());
  EXPECT_EQ(after->values(), again->values());
  EXPECT_FALSE(Simulate(c, Dir("bad").string(), Dir("missing").string()).ok());
}

TEST_F(SimRun, LogInfoShowsTheConfiguredRates) {
  Run("hrov", "rates", 60, false);
  auto reader = ingest::LogReader::Open((Dir("rates") / "survey.slog").string());
  ASSERT_TRUE(reader.ok());
  const auto s = ingest::Summarize(**reader);
  EXPECT_FALSE(s.error);
  EXPECT_EQ(s.backwards_in_source, 0u);
  EXPECT_NEAR(s.by_source.at("imu").RateHz(), 200.0, 1e-6);
  EXPECT_NEAR(s.by_source.at("mbes").RateHz(), 10.0, 1e-6);
  EXPECT_NEAR(s.by_source.at("dvl").RateHz(), 5.0, 1e-6);
  EXPECT_NEAR(s.by_source.at("pressure").RateHz(), 10.0, 1e-6);
  EXPECT_NEAR(s.by_source.at("svs").RateHz(), 1.0, 1e-6);
  ASSERT_TRUE(s.by_source.count("usbl"));
  EXPECT_LE(s.by_source.at("usbl").count, 61u);  // 1 Hz minus lost fixes
}

}  // namespace
}  // namespace strata::sim
