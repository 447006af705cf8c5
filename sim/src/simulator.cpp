#include "strata/sim/simulator.h"

#include <tbb/parallel_for.h>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <nlohmann/json.hpp>

#include "sensors.h"
#include "site_json.h"
#include "strata/ingest/log_writer.h"
#include "strata/mapping/frames.h"
#include "strata/sim/multibeam.h"
#include "strata/sim/truth_io.h"

namespace strata::sim {
namespace {

namespace fs = std::filesystem;
using nlohmann::json;

constexpr int kTickHz = 200;        // master clock = IMU rate; every sensor rate divides it
constexpr double kPitMarginM = 25;  // flat shore around the pit in the terrain grid
constexpr double kGridCellM = 0.25;

/// Ticks between samples of a sensor at `rate_hz` (rates must divide kTickHz).
int Every(double rate_hz) { return std::max(1, static_cast<int>(std::lround(kTickHz / rate_hz))); }

struct Site {
  mapping::SiteFrame frame{mapping::Geodetic{}};
  TerrainGrid terrain;
  double pit_length_m = 0, pit_width_m = 0, pit_depth_m = 0;
  double water_level_m = 0;
  double not_before_s = 0;  // surveys of a --base site start after its last one
  std::string terrain_source;
};

Result<Site> MakeSite(const SimConfig& c, const std::string& base_dir) {
  Site s;
  if (!base_dir.empty()) {
    const fs::path truth = fs::path(base_dir) / "truth";
    std::ifstream in(truth / "site.json");
    if (!in)
      return MakeError(ErrorCode::kInvalidArgument, "--base " + base_dir + ": no truth/site.json");
    json j;
    try {
      j = json::parse(in);
      s.frame = mapping::SiteFrame(
          {j.at("origin").at("lat_deg"), j.at("origin").at("lon_deg"), j.at("origin").at("h_m")});
      s.pit_length_m = j.at("pit").at("length_m");
      s.pit_width_m = j.at("pit").at("width_m");
      s.pit_depth_m = j.at("pit").at("depth_m");
      s.water_level_m = j.at("water_level_m");
      s.not_before_s = j.at("end_time_s").get<double>() + 86400;
      s.terrain_source = "base " + base_dir;
      auto grid = ReadTerrainLocal((truth / j.at("terrain_current").get<std::string>()).string());
      if (!grid) return grid.error();
      s.terrain = std::move(*grid);
    } catch (const json::exception& e) {
      return MakeError(ErrorCode::kInvalidArgument,
                       "--base " + base_dir + ": truth/site.json: " + e.what());
    }
    return s;
  }
  s.frame = mapping::SiteFrame({c.origin_lat_deg, c.origin_lon_deg, c.origin_h_m});
  s.pit_length_m = c.pit_length_m;
  s.pit_width_m = c.pit_width_m;
  s.pit_depth_m = c.pit_depth_m;
  s.water_level_m = c.water_level_m;
  if (!c.terrain_path.empty()) {
    auto grid = LoadDemAsPit(c.terrain_path, c.pit_length_m + 2 * kPitMarginM,
                             c.pit_width_m + 2 * kPitMarginM, c.pit_depth_m, c.water_level_m - 2.0,
                             kGridCellM);
    if (!grid) return grid.error();
    s.terrain = std::move(*grid);
    s.terrain_source = "dem " + c.terrain_path;
  } else {
    PitParams p;
    p.length_m = c.pit_length_m;
    p.width_m = c.pit_width_m;
    p.depth_m = c.pit_depth_m;
    p.benches = c.pit_benches;
    p.margin_m = kPitMarginM;
    p.cell_m = kGridCellM;
    p.boulders = c.pit_length_m > 60 ? 6 : 2;
    p.rim_elevation_m = c.water_level_m - 2.0;  // deep enough for the boat to turn outside
    p.max_elevation_m = c.water_level_m - 1.2;
    s.terrain = MakePit(p, c.seed);
    s.terrain_source = "parametric pit";
  }
  return s;
}

ingest::SoundSpeedProfile Ssp(const WaterParams& w, double offset_mps) {
  return ingest::SoundSpeedProfile({0.0, w.ssp_knee_m},
                                   {w.ssp_surface_mps + offset_mps, w.ssp_deep_mps + offset_mps});
}

std::string FormatDouble(double v) {
  char b[32];
  std::snprintf(b, sizeof b, "%.10g", v);
  return b;
}

void SetVec(proto::Vector3* v, const Eigen::Vector3d& x) {
  v->set_x(x.x());
  v->set_y(x.y());
  v->set_z(x.z());
}

proto::LogHeader MakeHeader(const SimConfig& c, const Site& site, const Mounts& believed, double t0,
                            int survey) {
  proto::LogHeader h;
  h.set_vehicle_id("sim-" + c.vehicle);
  h.set_vehicle_type(c.vehicle);
  h.set_start_time_s(t0);
  auto* s = h.mutable_site();
  s->set_name("sim-" + c.scenario);
  s->mutable_origin()->set_lat_deg(site.frame.origin().lat_deg);
  s->mutable_origin()->set_lon_deg(site.frame.origin().lon_deg);
  s->mutable_origin()->set_height_m(site.frame.origin().height_m);
  s->set_vertical_datum("origin ellipsoidal height");
  s->set_water_level_m(site.water_level_m);
  s->set_projected_crs(
      "EPSG:" + std::to_string(UtmEpsg(site.frame.origin().lat_deg, site.frame.origin().lon_deg)));
  for (const auto& [name, m] : believed) {
    auto* e = h.add_extrinsics();
    e->set_sensor(name);
    e->set_frame(name);
    SetVec(e->mutable_t_body_sensor_m(), m.t_body_sensor_m);
    auto* q = e->mutable_q_body_sensor();
    q->set_x(m.q_body_sensor.x());
    q->set_y(m.q_body_sensor.y());
    q->set_z(m.q_body_sensor.z());
    q->set_w(m.q_body_sensor.w());
  }
  h.set_writer("strata simulate 0.1.0");
  (*h.mutable_metadata())["scenario"] = c.scenario;
  (*h.mutable_metadata())["seed"] = std::to_string(c.seed);
  (*h.mutable_metadata())["survey"] = std::to_string(survey);
  // What a vehicle's navigation set-up knows about its site.
  (*h.mutable_metadata())["magnetic_declination_deg"] = "-1.5";  // = SiteMagneticFieldNed
  (*h.mutable_metadata())["water_density_kgpm3"] = FormatDouble(c.water.density_kgpm3);
  (*h.mutable_metadata())["gravity_mps2"] = FormatDouble(c.water.gravity_mps2);
  return h;
}

struct SurveyResult {
  double t0 = 0, t1 = 0, path_length_m = 0;
  uint64_t records = 0, pings = 0;
  double outage0 = 0, outage1 = 0;
};

Result<SurveyResult> RunSurvey(const SimConfig& c, const Site& site, double t_start,
                               const std::string& log_path, TumWriter& tum, int survey,
                               const std::function<void(double)>& progress) {
  const Mounts truth = TrueMounts(c.vehicle);
  const Mounts believed = BelievedMounts(truth, c.misalign_deg, c.misalign_m);
  const bool hrov = c.vehicle == "hrov";
  const double x0 = -site.pit_length_m / 2 + c.survey_inset_x_m, x1 = -x0;
  const double y0 = -site.pit_width_m / 2 + c.survey_inset_y_m, y1 = -y0;
  MotionParams mp;
  mp.surface_z_m = site.water_level_m;
  mp.speed_mps = c.speed_mps;
  mp.turn_radius_m = std::min(4.0, c.line_spacing_m / 2);
  if (hrov) {
    mp.depth_m = c.hrov_depth_m;
    mp.roll_amp_rad = mp.pitch_amp_rad = 0.01;
    mp.heave_amp_m = 0;
    mp.yaw_amp_rad = 0.005;
  }
  const Trajectory traj(
      LawnmowerWaypoints(x0, x1, y0, y1, c.line_spacing_m, c.cross_lines, c.turn_out_m), mp,
      t_start);
  const double t_end =
      c.duration_s > 0 ? std::min(traj.end_time(), t_start + c.duration_s) : traj.end_time();
  const int64_t ticks = static_cast<int64_t>(std::floor((t_end - t_start) * kTickHz));
  SurveyResult r;
  r.t0 = t_start;
  r.t1 = t_start + double(ticks) / kTickHz;
  r.path_length_m = std::min(traj.path_length(), c.speed_mps * (r.t1 - t_start));

  // GNSS outage centred where the vehicle passes the middle of the middle line.
  if (!hrov && c.gnss_outage_s > 0) {
    const int lines = static_cast<int>(std::floor((y1 - y0) / c.line_spacing_m + 1e-9)) + 1;
    const Eigen::Vector2d mid(0.5 * (x0 + x1), y0 + (lines / 2) * c.line_spacing_m);
    double best_t = t_start, best_d = INFINITY;
    // (Only over the first 80 % of the mission: the cross lines pass the middle too.)
    for (double t = t_start; t <= t_start + 0.8 * (r.t1 - t_start); t += 0.5) {
      Eigen::Vector3d p;
      Eigen::Quaterniond q;
      traj.Pose(t, p, q);
      const double d = (p.head<2>() - mid).norm();
      if (d < best_d) best_d = d, best_t = t;
    }
    r.outage0 = best_t - c.gnss_outage_s / 2;
    r.outage1 = best_t + c.gnss_outage_s / 2;
  }

  // USBL outage (hrov) centred in the mission.
  double usbl_off0 = 0, usbl_off1 = 0;
  if (hrov && c.usbl_outage_s > 0) {
    const double mid = 0.5 * (t_start + r.t1);
    usbl_off0 = mid - c.usbl_outage_s / 2;
    usbl_off1 = mid + c.usbl_outage_s / 2;
    r.outage0 = usbl_off0;
    r.outage1 = usbl_off1;
  }

  const ingest::SoundSpeedProfile ssp_true = Ssp(c.water, 0.0);
  const ingest::SoundSpeedProfile ssp_logged = Ssp(c.water, c.water.ssp_logged_offset_mps);
  const uint64_t seed = c.seed * 1000003ull + static_cast<uint64_t>(survey) * 7919ull;

  // Multibeam pings first, in parallel (the costly part), each from its own random stream.
  const int mb_every = Every(c.mbes.rate_hz), mb_phase = 5;
  const int64_t n_pings = ticks > mb_phase ? (ticks - mb_phase) / mb_every + 1 : 0;
  std::vector<proto::MultibeamPing> pings(static_cast<size_t>(n_pings));
  const Mount& mbes = truth.at("mbes");
  constexpr int64_t kChunk = 256;
  for (int64_t start = 0; start < n_pings; start += kChunk) {
    tbb::parallel_for(start, std::min(n_pings, start + kChunk), [&](int64_t k) {
      const double t = t_start + double(mb_phase + k * mb_every) / kTickHz;
      Eigen::Vector3d p;
      Eigen::Quaterniond q;
      traj.Pose(t, p, q);
      std::mt19937_64 rng(seed ^ (0x9E3779B97F4A7C15ull * static_cast<uint64_t>(k + 1)));
      pings[k] =
          MakePing(site.terrain, ssp_true, site.water_level_m, p + q * mbes.t_body_sensor_m,
                   q * mbes.q_body_sensor, c.mbes, c.noiseless, static_cast<uint32_t>(k), rng);
    });
    if (progress)
      progress(0.8 * double(std::min(n_pings, start + kChunk)) /
               double(std::max<int64_t>(1, n_pings)));
  }

  ImuModel imu(c.imu, c.water.gravity_mps2, c.noiseless, seed + 1);
  GnssModel gnss(c.gnss, hrov ? Mount{} : truth.at("gnss"), c.noiseless, seed + 2);
  DvlModel dvl(c.dvl, hrov ? truth.at("dvl") : Mount{}, c.noiseless, seed + 3);
  UsblModel usbl(c.usbl, hrov ? truth.at("usbl") : Mount{}, UsblTransceiver{}, c.noiseless,
                 seed + 4);
  PressureModel pressure(c.pressure, c.water, hrov ? truth.at("pressure") : Mount{}, c.noiseless,
                         seed + 5);

  auto writer = ingest::LogWriter::Open(log_path, MakeHeader(c, site, believed, t_start, survey));
  if (!writer) return writer.error();
  proto::LogRecord rec;
  std::optional<Error> failed;
  auto emit = [&](double t, const char* source) {
    rec.set_t(t);
    rec.set_source(source);
    if (auto w = (*writer)->Write(rec); !w && !failed) failed = w.error();
    rec.Clear();
  };
  const int mag_every = Every(c.imu.mag_rate_hz);
  constexpr double dt = 1.0 / kTickHz;
  Kinematics prev = traj.At(t_start - dt);
  for (int64_t n = 0; n <= ticks && !failed; ++n) {
    const double t = t_start + double(n) / kTickHz;
    const Kinematics k = traj.At(t);
    if (n % 2 == 0) tum.Write(t, k.p_map, k.q_map_body);  // truth at 100 Hz
    if (n % (kTickHz * 600) == 0) {  // the logged sound speed profile, every 10 minutes
      auto* svp = rec.mutable_sound_speed_profile();
      for (size_t i = 0; i < ssp_logged.depths().size(); ++i) {
        svp->add_depth_m(ssp_logged.depths()[i]);
        svp->add_speed_mps(ssp_logged.speeds()[i]);
      }
      emit(t, "svp");
    }
    imu.Sample(prev, k, dt, n % mag_every == 0, rec.mutable_imu());
    emit(t, "imu");
    prev = k;
    if (hrov) {
      if (n % Every(c.pressure.rate_hz) == 1) {
        pressure.Sample(k, site.water_level_m, rec.mutable_pressure());
        emit(t, "pressure");
      }
      if (n % Every(c.dvl.rate_hz) == 3) {
        const double d = site.water_level_m - k.p_map.z();
        dvl.Sample(k, site.terrain, ssp_true.SpeedAt(d), rec.mutable_dvl());
        emit(t, "dvl");
      }
      if (n % Every(c.usbl.rate_hz) == 7) {
        const bool off = t >= usbl_off0 && t < usbl_off1;
        if (usbl.Sample(t, k, site.frame, ssp_true, site.water_level_m, rec.mutable_usbl()) &&
            !off) {
          emit(t, "usbl");
        } else {
          rec.Clear();
        }
      }
    } else if (n % Every(c.gnss.rate_hz) == 2 && !(t >= r.outage0 && t < r.outage1)) {
      gnss.Sample(k, site.frame, rec.mutable_gnss());
      emit(t, "gnss");
    }
    if (n % kTickHz == 11) {  // sound speed at the transducer, 1 Hz
      const double d =
          std::max(0.0, site.water_level_m - (k.p_map + k.q_map_body * mbes.t_body_sensor_m).z());
      rec.mutable_sound_speed()->set_speed_mps(ssp_true.SpeedAt(d));
      rec.mutable_sound_speed()->set_depth_m(d);
      emit(t, "svs");
    }
    if (n >= mb_phase && (n - mb_phase) % mb_every == 0) {
      *rec.mutable_multibeam() = std::move(pings[(n - mb_phase) / mb_every]);
      emit(t, "mbes");
      ++r.pings;
    }
    if (progress && n % (kTickHz * 10) == 0)
      progress(0.8 + 0.2 * double(n) / double(std::max<int64_t>(1, ticks)));
  }
  if (failed) return *failed;
  if (auto cl = (*writer)->Close(); !cl) return cl.error();
  r.records = (*writer)->records_written();
  return r;
}

}  // namespace

Result<SimSummary> Simulate(const SimConfig& c, const std::string& out_dir,
                            const std::string& base_dir,
                            const std::function<void(double)>& progress) {
  std::error_code ec;
  fs::create_directories(fs::path(out_dir) / "truth", ec);
  if (ec)
    return MakeError(ErrorCode::kIo, "cannot create '" + out_dir + "/truth': " + ec.message());
  auto site_r = MakeSite(c, base_dir);
  if (!site_r) return site_r.error();
  Site& site = *site_r;
  const fs::path truth = fs::path(out_dir) / "truth";
  const bool dig = c.scenario == "excavation";
  const double t_start = std::max(c.start_time_s, site.not_before_s);

  SimSummary summary;
  json surveys = json::array();
  TumWriter tum((truth / "trajectory.tum").string());
  auto run = [&](int survey, double t0, const std::string& name, double p0,
                 double p1) -> Result<SurveyResult> {
    const std::string path = (fs::path(out_dir) / name).string();
    auto r = RunSurvey(c, site, t0, path, tum, survey, [&](double f) {
      if (progress) progress(p0 + f * (p1 - p0));
    });
    if (!r) return r.error();
    summary.logs.push_back(path);
    summary.records += r->records;
    summary.pings += r->pings;
    summary.path_length_m += r->path_length_m;
    summary.duration_s += r->t1 - r->t0;
    json s = {{"log", name},           {"start_time_s", r->t0},
              {"end_time_s", r->t1},   {"path_length_m", r->path_length_m},
              {"records", r->records}, {"pings", r->pings}};
    if (r->outage1 > r->outage0)
      s[c.vehicle == "hrov" ? "usbl_outage_s" : "gnss_outage_s"] = {r->outage0, r->outage1};
    surveys.push_back(s);
    return r;
  };

  json site_json;
  std::string current;
  if (!dig) {
    auto r = run(1, t_start, "survey.slog", 0.0, 1.0);
    if (!r) return r.error();
    auto w = WriteTerrainFiles(site.terrain, site.frame, truth.string(), "", kGridCellM);
    if (!w) return w.error();
    current = *w;
    site_json["end_time_s"] = r->t1;
  } else {
    auto r1 = run(1, t_start, "survey_1.slog", 0.0, 0.5);
    if (!r1) return r1.error();
    if (auto w = WriteTerrainFiles(site.terrain, site.frame, truth.string(), "_before", kGridCellM);
        !w)
      return w.error();
    // The dig: a trench across the middle of the floor, 2 m deep, between the surveys.
    Excavation e;
    e.path_m = {{-0.2 * site.pit_length_m, -0.05 * site.pit_width_m},
                {0.2 * site.pit_length_m, 0.05 * site.pit_width_m}};
    e.depth_m = 2.0;
    e.width_m = 3.0;
    e.side_slope = 1.0;
    summary.removed_volume_m3 = Excavate(site.terrain, e);
    site_json["excavation"] = {
        {"path_m", {{e.path_m[0].x(), e.path_m[0].y()}, {e.path_m[1].x(), e.path_m[1].y()}}},
        {"depth_m", e.depth_m},
        {"width_m", e.width_m},
        {"side_slope", e.side_slope},
        {"time_s", r1->t1 + 3600},
        {"removed_volume_m3", summary.removed_volume_m3}};
    auto r2 = run(2, r1->t1 + 86400, "survey_2.slog", 0.5, 1.0);
    if (!r2) return r2.error();
    auto w = WriteTerrainFiles(site.terrain, site.frame, truth.string(), "_after", kGridCellM);
    if (!w) return w.error();
    current = *w;
    site_json["end_time_s"] = r2->t1;
  }
  if (auto cl = tum.Close(); !cl) return cl.error();

  site_json.update(SiteJson(c, site.frame, site.water_level_m,
                            {site.pit_length_m, site.pit_width_m, site.pit_depth_m}, site.terrain,
                            site.terrain_source));
  site_json["terrain_current"] = current;
  site_json["surveys"] = surveys;
  std::ofstream out(truth / "site.json");
  out << site_json.dump(2) << "\n";
  if (!out) return MakeError(ErrorCode::kIo, "cannot write " + (truth / "site.json").string());
  return summary;
}

}  // namespace strata::sim
