#include "survey.h"

#include <tbb/parallel_for.h>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <optional>
#include <vector>

#include "sensors.h"
#include "strata/ingest/log_writer.h"
#include "strata/sim/multibeam.h"

namespace strata::sim {
namespace {

constexpr int kTickHz = 200;  // master clock = IMU rate; every sensor rate divides it

/// Ticks between samples of a sensor at `rate_hz` (rates must divide kTickHz).
int Every(double rate_hz) { return std::max(1, static_cast<int>(std::lround(kTickHz / rate_hz))); }

ingest::SoundSpeedProfile Ssp(const WaterOptions& w, double offset_mps) {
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

proto::LogHeader MakeHeader(const SimOptions& c, const Site& site, const Mounts& believed,
                            double t0, int survey) {
  proto::LogHeader h;
  h.set_vehicle_id("sim-" + c.vehicle);
  h.set_vehicle_type(c.vehicle);
  h.set_start_time_s(t0);
  auto* s = h.mutable_site();
  s->set_name(site.name);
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

constexpr int kMbPhase = 5;  // the tick of the first multibeam ping

/// A survey's plan: the vehicle's mounts (true and as believed), the lawnmower pattern's
/// bounds, the trajectory over it and the number of master-clock ticks the survey runs.
struct SurveyPlan {
  Mounts truth, believed;
  bool hrov = false;
  double x0 = 0, x1 = 0, y0 = 0, y1 = 0;
  Trajectory traj;
  int64_t ticks = 0;
};

/// Plans the survey starting at `t_start`: the pattern inset in the pit, the vehicle's
/// motion (an hrov at depth, steadier), cut to `c.duration_s` if that is set.
SurveyPlan PlanSurvey(const SimOptions& c, const Site& site, double t_start) {
  Mounts truth = TrueMounts(c.vehicle);
  Mounts believed = BelievedMounts(truth, c.misalign_deg, c.misalign_m);
  const bool hrov = c.vehicle == "hrov";
  const double x0 = -site.pit_length_m / 2 + c.survey_inset_x_m, x1 = -x0;
  const double y0 = -site.pit_width_m / 2 + c.survey_inset_y_m, y1 = -y0;
  MotionOptions mp;
  mp.surface_z_m = site.water_level_m;
  mp.speed_mps = c.speed_mps;
  mp.turn_radius_m = std::min(4.0, c.line_spacing_m / 2);
  if (hrov) {
    mp.depth_m = c.hrov_depth_m;
    mp.roll_amp_rad = mp.pitch_amp_rad = 0.01;
    mp.heave_amp_m = 0;
    mp.yaw_amp_rad = 0.005;
  }
  Trajectory traj(LawnmowerWaypoints(x0, x1, y0, y1, c.line_spacing_m, c.cross_lines, c.turn_out_m),
                  mp, t_start);
  const double t_end =
      c.duration_s > 0 ? std::min(traj.end_time(), t_start + c.duration_s) : traj.end_time();
  const int64_t ticks = static_cast<int64_t>(std::floor((t_end - t_start) * kTickHz));
  return SurveyPlan{
      std::move(truth), std::move(believed), hrov, x0, x1, y0, y1, std::move(traj), ticks};
}

/// The GNSS outage (an asv's) into `r`: centred where the vehicle passes the middle of the
/// middle line, found on a 0.5 s grid of the trajectory.
void PlaceGnssOutage(const SimOptions& c, const SurveyPlan& plan, double t_start, SurveyResult& r) {
  const double x0 = plan.x0, x1 = plan.x1, y0 = plan.y0, y1 = plan.y1;
  const int lines = static_cast<int>(std::floor((y1 - y0) / c.line_spacing_m + 1e-9)) + 1;
  const Eigen::Vector2d mid(0.5 * (x0 + x1), y0 + (lines / 2) * c.line_spacing_m);
  double best_t = t_start, best_d = INFINITY;
  // (Only over the first 80 % of the mission: the cross lines pass the middle too.)
  for (double t = t_start; t <= t_start + 0.8 * (r.t1 - t_start); t += 0.5) {
    Eigen::Vector3d p;
    Eigen::Quaterniond q;
    plan.traj.Pose(t, p, q);
    const double d = (p.head<2>() - mid).norm();
    if (d < best_d) best_d = d, best_t = t;
  }
  r.outage0 = best_t - c.gnss_outage_s / 2;
  r.outage1 = best_t + c.gnss_outage_s / 2;
}

/// The USBL outage (an hrov's) into `r` and [`off0`, `off1`): centred in the mission.
void PlaceUsblOutage(const SimOptions& c, double t_start, SurveyResult& r, double& off0,
                     double& off1) {
  const double mid = 0.5 * (t_start + r.t1);
  off0 = mid - c.usbl_outage_s / 2;
  off1 = mid + c.usbl_outage_s / 2;
  r.outage0 = off0;
  r.outage1 = off1;
}

/// The multibeam pings of the whole survey, computed first and in parallel (the costly
/// part), each from its own random stream; `progress` runs 0 to 0.8 over them.
std::vector<proto::MultibeamPing> SimulatePings(const SimOptions& c, const Site& site,
                                                const SurveyPlan& plan, double t_start,
                                                const ingest::SoundSpeedProfile& ssp_true,
                                                uint64_t seed,
                                                const std::function<void(double)>& progress) {
  const int64_t ticks = plan.ticks;
  const Trajectory& traj = plan.traj;
  const int mb_every = Every(c.mbes.rate_hz), mb_phase = kMbPhase;
  const int64_t n_pings = ticks > mb_phase ? (ticks - mb_phase) / mb_every + 1 : 0;
  std::vector<proto::MultibeamPing> pings(static_cast<size_t>(n_pings));
  const Mount& mbes = plan.truth.at("mbes");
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
  return pings;
}

/// The sensor models of a survey but the multibeam, each on its own random stream.
struct SurveySensors {
  ImuModel imu;
  GnssModel gnss;
  DvlModel dvl;
  UsblModel usbl;
  PressureModel pressure;
};

/// The models, constructed in this order, on streams seed + 1 to seed + 5; the sensors
/// the vehicle does not carry get an identity mount.
SurveySensors MakeSensors(const SimOptions& c, const SurveyPlan& plan, uint64_t seed) {
  const bool hrov = plan.hrov;
  const Mounts& truth = plan.truth;
  return SurveySensors{ImuModel(c.imu, c.water.gravity_mps2, c.noiseless, seed + 1),
                       GnssModel(c.gnss, hrov ? Mount{} : truth.at("gnss"), c.noiseless, seed + 2),
                       DvlModel(c.dvl, hrov ? truth.at("dvl") : Mount{}, c.noiseless, seed + 3),
                       UsblModel(c.usbl, hrov ? truth.at("usbl") : Mount{}, UsblTransceiver{},
                                 c.noiseless, seed + 4),
                       PressureModel(c.pressure, c.water, hrov ? truth.at("pressure") : Mount{},
                                     c.noiseless, seed + 5)};
}

/// The record being filled and the log it goes to; the first write error is kept (and
/// ends the tick loop).
struct SurveyLog {
  explicit SurveyLog(ingest::LogWriter& w) : writer(w) {}

  ingest::LogWriter& writer;
  proto::LogRecord rec;
  std::optional<Error> failed;

  /// Stamps the record with `t` and `source`, writes it and clears it for the next one.
  void Emit(double t, const char* source) {
    rec.set_t(t);
    rec.set_source(source);
    if (auto w = writer.Write(rec); !w && !failed) failed = w.error();
    rec.Clear();
  }
};

/// What the ticks of a survey's log share.
struct SurveyTicks {
  const SimOptions& c;
  const Site& site;
  const SurveyPlan& plan;
  double t_start;
  const ingest::SoundSpeedProfile& ssp_true;
  const ingest::SoundSpeedProfile& ssp_logged;
  double usbl_off0, usbl_off1;  // the USBL outage (hrov)
  SurveySensors& sensors;
  std::vector<proto::MultibeamPing>& pings;  // moved out one by one as they are written
  TumWriter& tum;
  SurveyLog& log;
  SurveyResult& r;
};

/// The logged sound speed profile (every 10 minutes).
void EmitSvp(SurveyTicks& s, double t) {
  auto* svp = s.log.rec.mutable_sound_speed_profile();
  for (size_t i = 0; i < s.ssp_logged.depths().size(); ++i) {
    svp->add_depth_m(s.ssp_logged.depths()[i]);
    svp->add_speed_mps(s.ssp_logged.speeds()[i]);
  }
  s.log.Emit(t, "svp");
}

/// The position sensors due at tick `n`: pressure, DVL and USBL (a fix lost, or in the
/// outage, writes nothing) on an hrov; GNSS outside its outage on an asv.
void EmitPositionSensors(SurveyTicks& s, int64_t n, double t, const Kinematics& k) {
  const SimOptions& c = s.c;
  const Site& site = s.site;
  SurveySensors& m = s.sensors;
  SurveyLog& log = s.log;
  if (s.plan.hrov) {
    if (n % Every(c.pressure.rate_hz) == 1) {
      m.pressure.Sample(k, site.water_level_m, log.rec.mutable_pressure());
      log.Emit(t, "pressure");
    }
    if (n % Every(c.dvl.rate_hz) == 3) {
      const double d = site.water_level_m - k.p_map.z();
      m.dvl.Sample(k, site.terrain, s.ssp_true.SpeedAt(d), log.rec.mutable_dvl());
      log.Emit(t, "dvl");
    }
    if (n % Every(c.usbl.rate_hz) == 7) {
      const bool off = t >= s.usbl_off0 && t < s.usbl_off1;
      if (m.usbl.Sample(t, k, site.frame, s.ssp_true, site.water_level_m, log.rec.mutable_usbl()) &&
          !off) {
        log.Emit(t, "usbl");
      } else {
        log.rec.Clear();
      }
    }
  } else if (n % Every(c.gnss.rate_hz) == 2 && !(t >= s.r.outage0 && t < s.r.outage1)) {
    m.gnss.Sample(k, site.frame, log.rec.mutable_gnss());
    log.Emit(t, "gnss");
  }
}

/// The sound speed at the transducer (1 Hz).
void EmitSoundSpeed(SurveyTicks& s, double t, const Kinematics& k) {
  const Mount& mbes = s.plan.truth.at("mbes");
  const double d =
      std::max(0.0, s.site.water_level_m - (k.p_map + k.q_map_body * mbes.t_body_sensor_m).z());
  s.log.rec.mutable_sound_speed()->set_speed_mps(s.ssp_true.SpeedAt(d));
  s.log.rec.mutable_sound_speed()->set_depth_m(d);
  s.log.Emit(t, "svs");
}

/// The master-clock loop, tick by tick in time order: the truth pose (100 Hz), then the
/// records due at the tick, in a fixed order; `progress` runs 0.8 to 1. Stops at the
/// first write error.
void WriteTicks(SurveyTicks& s, const std::function<void(double)>& progress) {
  const SimOptions& c = s.c;
  const Trajectory& traj = s.plan.traj;
  const int64_t ticks = s.plan.ticks;
  const double t_start = s.t_start;
  const int mb_every = Every(c.mbes.rate_hz), mb_phase = kMbPhase;
  const int mag_every = Every(c.imu.mag_rate_hz);
  constexpr double dt = 1.0 / kTickHz;
  Kinematics prev = traj.At(t_start - dt);
  for (int64_t n = 0; n <= ticks && !s.log.failed; ++n) {
    const double t = t_start + double(n) / kTickHz;
    const Kinematics k = traj.At(t);
    if (n % 2 == 0) s.tum.Write(t, k.p_map, k.q_map_body);  // truth at 100 Hz
    if (n % (kTickHz * 600) == 0) EmitSvp(s, t);
    s.sensors.imu.Sample(prev, k, dt, n % mag_every == 0, s.log.rec.mutable_imu());
    s.log.Emit(t, "imu");
    prev = k;
    EmitPositionSensors(s, n, t, k);
    if (n % kTickHz == 11) EmitSoundSpeed(s, t, k);
    if (n >= mb_phase && (n - mb_phase) % mb_every == 0) {
      *s.log.rec.mutable_multibeam() = std::move(s.pings[(n - mb_phase) / mb_every]);
      s.log.Emit(t, "mbes");
      ++s.r.pings;
    }
    if (progress && n % (kTickHz * 10) == 0)
      progress(0.8 + 0.2 * double(n) / double(std::max<int64_t>(1, ticks)));
  }
}

}  // namespace

/// One survey: plans it, places the outages, simulates the pings, then writes the log at
/// `log_path` and the truth trajectory to `tum`.
Result<SurveyResult> RunSurvey(const SimOptions& c, const Site& site, double t_start,
                               const std::string& log_path, TumWriter& tum, int survey,
                               const std::function<void(double)>& progress) {
  const SurveyPlan plan = PlanSurvey(c, site, t_start);
  SurveyResult r;
  r.t0 = t_start;
  r.t1 = t_start + double(plan.ticks) / kTickHz;
  r.path_length_m = std::min(plan.traj.path_length(), c.speed_mps * (r.t1 - t_start));
  if (!plan.hrov && c.gnss_outage_s > 0) PlaceGnssOutage(c, plan, t_start, r);
  double usbl_off0 = 0, usbl_off1 = 0;
  if (plan.hrov && c.usbl_outage_s > 0) PlaceUsblOutage(c, t_start, r, usbl_off0, usbl_off1);

  const ingest::SoundSpeedProfile ssp_true = Ssp(c.water, 0.0);
  const ingest::SoundSpeedProfile ssp_logged = Ssp(c.water, c.water.ssp_logged_offset_mps);
  const uint64_t seed = c.seed * 1000003ull + static_cast<uint64_t>(survey) * 7919ull;
  std::vector<proto::MultibeamPing> pings =
      SimulatePings(c, site, plan, t_start, ssp_true, seed, progress);
  SurveySensors sensors = MakeSensors(c, plan, seed);

  auto writer =
      ingest::LogWriter::Open(log_path, MakeHeader(c, site, plan.believed, t_start, survey));
  if (!writer) return writer.error();
  SurveyLog log(**writer);
  SurveyTicks run{c,         site,    plan,  t_start, ssp_true, ssp_logged, usbl_off0,
                  usbl_off1, sensors, pings, tum,     log,      r};
  WriteTicks(run, progress);
  if (log.failed) return *log.failed;
  if (auto cl = (*writer)->Close(); !cl) return cl.error();
  r.records = (*writer)->records_written();
  return r;
}

}  // namespace strata::sim
