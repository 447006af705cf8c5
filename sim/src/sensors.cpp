#include "sensors.h"

#include <cmath>

#include "strata/mapping/frames.h"
#include "strata/sim/multibeam.h"

namespace strata::sim {
namespace {

constexpr double kDeg = M_PI / 180;

void Set(proto::Vector3* v, const Eigen::Vector3d& x) {
  v->set_x(x.x());
  v->set_y(x.y());
  v->set_z(x.z());
}

Eigen::Vector3d Gauss3(std::mt19937_64& rng, double sigma) {
  std::normal_distribution<double> g(0.0, 1.0);
  const double a = g(rng), b = g(rng), c = g(rng);
  return sigma * Eigen::Vector3d(a, b, c);
}

void Diag3(proto::Covariance3* cov, double a, double b, double c) {
  const double m[9] = {a, 0, 0, 0, b, 0, 0, 0, c};
  for (double v : m) cov->add_m(v);
}

}  // namespace

GaussMarkov3::GaussMarkov3(double sigma, double tau_s, double dt_s, std::mt19937_64& rng)
    : phi_(std::exp(-dt_s / tau_s)),
      q_(sigma * std::sqrt(1 - phi_ * phi_)),
      x_(Gauss3(rng, sigma)) {}

const Eigen::Vector3d& GaussMarkov3::Step(std::mt19937_64& rng) {
  x_ = phi_ * x_ + Gauss3(rng, q_);
  return x_;
}

Eigen::Vector3d SiteMagneticFieldNed() {
  const double f = 44.0, inc = 55.0 * kDeg, dec = -1.5 * kDeg;
  return f * Eigen::Vector3d(std::cos(inc) * std::cos(dec), std::cos(inc) * std::sin(dec),
                             std::sin(inc));
}

ImuModel::ImuModel(const ImuNoise& n, double gravity_mps2, bool noiseless, uint64_t seed)
    : n_(n),
      g_(gravity_mps2),
      noiseless_(noiseless),
      rng_(seed),
      gyro_b0_(Gauss3(rng_, noiseless ? 0 : n.gyro_turn_on_bias_deg_per_s * kDeg)),
      accel_b0_(Gauss3(rng_, noiseless ? 0 : n.accel_turn_on_bias_mg * 1e-3 * 9.80665)),
      hard_iron_(noiseless ? Eigen::Vector3d::Zero()
                           : Eigen::Vector3d(Eigen::Vector3d(0.6, -0.48, 0.64).normalized() *
                                             n.mag_hard_iron_ut)),
      gyro_gm_(noiseless ? 0 : n.gyro_bias_instability_deg_per_h * kDeg / 3600,
               n.bias_correlation_s, 1 / n.rate_hz, rng_),
      accel_gm_(noiseless ? 0 : n.accel_bias_instability_ug * 1e-6 * 9.80665, n.bias_correlation_s,
                1 / n.rate_hz, rng_) {}

void ImuModel::Sample(const Kinematics& prev, const Kinematics& k, double dt, bool with_mag,
                      proto::Imu* out) {
  // Mean body rate over the interval: the delta-angle log(q_prev^-1 q_now) / dt.
  const Eigen::AngleAxisd delta(prev.q_map_body.conjugate() * k.q_map_body);
  Eigen::Vector3d w = delta.axis() * (delta.angle() / dt);
  // Mean specific force, f = R_body_map (dv / dt - g), g = (0, 0, -g) in ENU, rotated at
  // the interval's middle attitude.
  const Eigen::Quaterniond q_mid = prev.q_map_body.slerp(0.5, k.q_map_body);
  Eigen::Vector3d f = q_mid.conjugate() * ((k.v_map - prev.v_map) / dt + Eigen::Vector3d(0, 0, g_));
  if (!noiseless_) {
    // White noise per sample: sigma = random walk coefficient * sqrt(rate).
    const double sw = n_.gyro_arw_deg_per_sqrt_h * kDeg / 60 * std::sqrt(n_.rate_hz);
    const double sf = n_.accel_vrw_mps_per_sqrt_h / 60 * std::sqrt(n_.rate_hz);
    w += gyro_b0_ + gyro_gm_.Step(rng_) + Gauss3(rng_, sw);
    f += accel_b0_ + accel_gm_.Step(rng_) + Gauss3(rng_, sf);
  }
  Set(out->mutable_angular_rate_radps(), w);
  Set(out->mutable_specific_force_mps2(), f);
  out->set_temperature_c(18.0);
  if (with_mag) {
    const Eigen::Quaterniond q_ned_body = mapping::EnuToNed(k.q_map_body);
    Eigen::Vector3d m = q_ned_body.conjugate() * SiteMagneticFieldNed() + hard_iron_;
    if (!noiseless_) m += Gauss3(rng_, n_.mag_sigma_ut);
    Set(out->mutable_magnetic_field_ut(), m);
  }
}

GnssModel::GnssModel(const GnssNoise& n, const Mount& antenna, bool noiseless, uint64_t seed)
    : n_(n), m_(antenna), noiseless_(noiseless), rng_(seed) {}

void GnssModel::Sample(const Kinematics& k, const mapping::SiteFrame& site, proto::Gnss* out) {
  std::normal_distribution<double> g(0.0, 1.0);
  Eigen::Vector3d p = k.p_map + k.q_map_body * m_.t_body_sensor_m;
  const Eigen::Vector3d x_map = k.q_map_body * Eigen::Vector3d::UnitX();
  double heading = std::atan2(x_map.x(), x_map.y());
  if (!noiseless_) {
    const double e = g(rng_), nn = g(rng_), u = g(rng_), hd = g(rng_);
    p += Eigen::Vector3d(n_.sigma_h_m * e, n_.sigma_h_m * nn, n_.sigma_v_m * u);
    heading += n_.heading_sigma_deg * kDeg * hd;
  }
  heading = std::fmod(heading + 2 * M_PI, 2 * M_PI);
  const mapping::Geodetic geo = site.ToGeodetic(p);
  out->mutable_position()->set_lat_deg(geo.lat_deg);
  out->mutable_position()->set_lon_deg(geo.lon_deg);
  out->mutable_position()->set_height_m(geo.height_m);
  out->set_fix(proto::Gnss::RTK_FIXED);
  Diag3(out->mutable_cov_enu_m2(), n_.sigma_h_m * n_.sigma_h_m, n_.sigma_h_m * n_.sigma_h_m,
        n_.sigma_v_m * n_.sigma_v_m);
  out->set_satellites(17);
  out->set_heading_rad(heading);
  out->set_heading_sigma_rad(n_.heading_sigma_deg * kDeg);
}

DvlModel::DvlModel(const DvlNoise& n, const Mount& dvl, bool noiseless, uint64_t seed)
    : n_(n), m_(dvl), noiseless_(noiseless), rng_(seed) {}

void DvlModel::Sample(const Kinematics& k, const TerrainGrid& terrain, double sound_speed_mps,
                      proto::Dvl* out) {
  std::normal_distribution<double> g(0.0, 1.0);
  std::uniform_real_distribution<double> u(0.0, 1.0);
  // Velocity of the DVL over ground in its own frame, lever-arm term included:
  // v_dvl = R_dvl_body (R_body_map v_map + omega_body x t_body_dvl).
  const Eigen::Vector3d v_body = k.q_map_body.conjugate() * k.v_map;
  Eigen::Vector3d v =
      m_.q_body_sensor.conjugate() * (v_body + k.omega_body.cross(m_.t_body_sensor_m));
  // Four Janus beams at beam_angle from the DVL's z axis; bottom lock needs three.
  const Eigen::Vector3d origin = k.p_map + k.q_map_body * m_.t_body_sensor_m;
  const Eigen::Quaterniond q_map_dvl = k.q_map_body * m_.q_body_sensor;
  const ingest::SoundSpeedProfile straight({0.0}, {sound_speed_mps});
  const double ba = n_.beam_angle_deg * kDeg;
  int valid = 0;
  double altitude = 0;
  for (int b = 0; b < 4; ++b) {
    const double az = b * M_PI / 2;
    const Eigen::Vector3d dir(std::sin(ba) * std::cos(az), std::sin(ba) * std::sin(az),
                              std::cos(ba));
    const BeamHit hit =
        CastBeam(terrain, straight, 0.0, origin, q_map_dvl * dir, n_.max_altitude_m / std::cos(ba));
    auto* beam = out->add_beams();
    const bool dropped = !noiseless_ && u(rng_) < n_.dropout_frac;
    const bool ok = hit.hit && !dropped && hit.incidence_rad <= n_.max_incidence_deg * kDeg;
    beam->set_valid(ok);
    beam->set_range_m(ok ? hit.range_m : 0.0);
    beam->set_velocity_mps(ok ? v.dot(dir) : 0.0);
    if (ok) {
      ++valid;
      altitude += hit.range_m * std::cos(ba);
    }
  }
  const bool lock = valid >= 3;
  const double sigma = n_.sigma_frac * v.norm() + n_.sigma_mps;
  if (!noiseless_) {
    v += Gauss3(rng_, sigma);
    if (u(rng_) < n_.outlier_frac) v += Gauss3(rng_, n_.outlier_mps);  // multipath
  }
  out->set_track(proto::Dvl::BOTTOM);
  out->set_valid(lock);
  if (lock) Set(out->mutable_v_dvl_mps(), v);
  Diag3(out->mutable_velocity_cov_m2ps2(), sigma * sigma, sigma * sigma, sigma * sigma);
  out->set_altitude_m(valid ? altitude / valid : 0.0);
  out->set_figure_of_merit_mps(sigma);
  out->set_sound_speed_mps(sound_speed_mps);
}

UsblModel::UsblModel(const UsblNoise& n, const Mount& transponder, UsblTransceiver trx,
                     bool noiseless, uint64_t seed)
    : n_(n), m_(transponder), trx_(trx), noiseless_(noiseless), rng_(seed) {}

bool UsblModel::Sample(double t, const Kinematics& k, const mapping::SiteFrame& site,
                       const ingest::SoundSpeedProfile& ssp, double water_level_m,
                       proto::Usbl* out) {
  std::normal_distribution<double> g(0.0, 1.0);
  std::uniform_real_distribution<double> u(0.0, 1.0);
  if (!noiseless_ && n_.lost_frac > 0) {
    // Lost fixes in bursts: burst lengths U(min, max), gaps exponential with the mean that
    // makes the long-run lost fraction lost_frac.
    const double mean_burst = 0.5 * (n_.burst_min_s + n_.burst_max_s);
    const double mean_gap = mean_burst * (1 - n_.lost_frac) / n_.lost_frac;
    std::exponential_distribution<double> gap(1 / mean_gap);
    if (!started_) {
      next_burst_ = t + gap(rng_);
      started_ = true;
    }
    while (t >= next_burst_) {
      burst_end_ = next_burst_ + n_.burst_min_s + u(rng_) * (n_.burst_max_s - n_.burst_min_s);
      next_burst_ = burst_end_ + gap(rng_);
    }
    if (t < burst_end_) return false;
  }
  const Eigen::Vector3d target = k.p_map + k.q_map_body * m_.t_body_sensor_m;
  const Eigen::Quaterniond q_ned_trx(Eigen::AngleAxisd(trx_.heading_rad, Eigen::Vector3d::UnitZ()));
  const Eigen::Vector3d delta_ned = mapping::EnuToNed(target - trx_.p_map);
  Eigen::Vector3d p = q_ned_trx.conjugate() * delta_ned;  // in the transceiver frame
  const double slant = p.norm();
  const double sigma = n_.sigma_m + n_.sigma_frac * slant;
  if (!noiseless_) {
    p += Gauss3(rng_, sigma);
    if (u(rng_) < n_.outlier_frac) {
      const Eigen::Vector3d dir = Gauss3(rng_, 1.0).normalized();
      p += (n_.outlier_min_m + u(rng_) * (n_.outlier_max_m - n_.outlier_min_m)) * dir;
    }
  }
  // Effective sound speed over the depths the ping crosses (what the system assumed):
  // the harmonic mean, as travel time is the integral of ds / c.
  const double d0 = water_level_m - trx_.p_map.z(), d1 = water_level_m - target.z();
  double slowness = 0;
  for (int i = 0; i < 16; ++i) slowness += 1 / ssp.SpeedAt(d0 + (i + 0.5) / 16 * (d1 - d0));
  const double c = 16 / slowness;
  out->set_kind(proto::Usbl::USBL);
  out->set_target("vehicle");
  Set(out->mutable_p_transceiver_target_m(), p);
  const mapping::Geodetic ref = site.ToGeodetic(trx_.p_map);
  out->mutable_reference_geodetic()->set_lat_deg(ref.lat_deg);
  out->mutable_reference_geodetic()->set_lon_deg(ref.lon_deg);
  out->mutable_reference_geodetic()->set_height_m(ref.height_m);
  auto* q = out->mutable_q_ned_transceiver();
  q->set_x(q_ned_trx.x());
  q->set_y(q_ned_trx.y());
  q->set_z(q_ned_trx.z());
  q->set_w(q_ned_trx.w());
  Diag3(out->mutable_cov_m2(), sigma * sigma, sigma * sigma, sigma * sigma);
  out->set_slant_range_m(p.norm());
  out->set_travel_time_s(2 * p.norm() / c);
  out->set_sound_speed_mps(c);
  return true;
}

PressureModel::PressureModel(const PressureNoise& n, const WaterOptions& w, const Mount& sensor,
                             bool noiseless, uint64_t seed)
    : n_(n), w_(w), m_(sensor), noiseless_(noiseless), rng_(seed) {}

void PressureModel::Sample(const Kinematics& k, double water_level_m, proto::Pressure* out) {
  std::normal_distribution<double> g(0.0, 1.0);
  const Eigen::Vector3d p = k.p_map + k.q_map_body * m_.t_body_sensor_m;
  const double depth = std::max(0.0, water_level_m - p.z());
  double pa = w_.atmosphere_pa + w_.density_kgpm3 * w_.gravity_mps2 * depth;
  if (!noiseless_) pa += n_.sigma_pa * g(rng_);
  out->set_pressure_pa(pa);
  out->set_temperature_c(12.0);
}

}  // namespace strata::sim
