#include "strata/ingest/localizer.h"

#include <GeographicLib/NormalGravity.hpp>
#include <algorithm>
#include <array>
#include <boost/math/distributions/chi_squared.hpp>
#include <chrono>
#include <cmath>
#include <filesystem>
#include <optional>

#include "strata/ingest/log_reader.h"
#include "strata/ingest/sound_speed.h"
#include "strata/mapping/frames.h"
#include "strata/mapping/site_frame.h"

#include "eskf.h"

namespace strata::ingest {
namespace {

using namespace eskf;  // NOLINT(google-build-using-namespace): the filter core, internal

Vec3 ToVec(const proto::Vector3& v) { return {v.x(), v.y(), v.z()}; }

// ---------------------------------------------------------------- events

enum class Kind : uint8_t { kImu, kDvl, kUsbl, kPressure, kGnss, kSvp, kSvs };

/// One record, compact (most are IMU samples): a, b, c = rate, specific force, field.
struct Event {
  double t = 0;
  Kind kind = Kind::kImu;
  bool flag = false;  // imu: has mag; dvl: bottom lock; gnss: has heading
  int source = 0;     // index into the source table
  int aux = -1;       // index of the aid's extra fields
  Vec3 a = Vec3::Zero(), b = Vec3::Zero(), c = Vec3::Zero();
  double s1 = 0;
};

/// The rest of an aid record.
struct Aux {
  int kind2 = 0;  // usbl kind, gnss fix, profile index
  Mat3 cov = Mat3::Zero();
  Quat q = Quat::Identity();
  double s2 = 0;
};

struct Extrinsic {
  Vec3 t = Vec3::Zero();
  Mat3 r = Mat3::Identity();  // sensor -> body
  bool known = false;
};

Mat3 Cov3(const proto::Covariance3& c, double floor_sigma) {
  Mat3 m = Mat3::Zero();
  if (c.m_size() == 9) {
    for (int i = 0; i < 9; ++i) m(i / 3, i % 3) = c.m(i);
  }
  m = 0.5 * (m + m.transpose()).eval();
  for (int i = 0; i < 3; ++i) m(i, i) = std::max(m(i, i), 0.0) + floor_sigma * floor_sigma;
  return m;
}

struct Node {
  double t = 0;
  Nominal x;  // filtered, then smoothed
  Mat15 P;
};
/// What the smoother needs of a node besides the filtered state: the prediction into it
/// and the transition from the previous node.
struct Prediction {
  Nominal x_pred;
  Mat15 P_pred, phi;
};

/// Hard-iron offset by a least-squares circle fit of the horizontal body components
/// (sphere fit when the samples span enough tilt to observe z). Returns false when the
/// headings covered are too few to tell.
bool FitHardIron(const std::vector<Vec3>& m, Vec3& b) {
  b.setZero();
  if (m.size() < 50) return false;
  double zmin = INFINITY, zmax = -INFINITY;
  for (const Vec3& s : m) zmin = std::min(zmin, s.z()), zmax = std::max(zmax, s.z());
  const bool sphere = zmax - zmin > 10.0;  // uT: enough tilt for the vertical offset
  const int n = sphere ? 4 : 3;
  Eigen::MatrixXd A(m.size(), n);
  Eigen::VectorXd y(m.size());
  for (size_t i = 0; i < m.size(); ++i) {
    const Vec3& s = m[i];
    A(i, 0) = 2 * s.x();
    A(i, 1) = 2 * s.y();
    if (sphere) A(i, 2) = 2 * s.z();
    A(i, n - 1) = 1;
    y(i) = sphere ? s.squaredNorm() : s.head<2>().squaredNorm();
  }
  Eigen::JacobiSVD<Eigen::MatrixXd> svd(A, Eigen::ComputeThinU | Eigen::ComputeThinV);
  const auto& sv = svd.singularValues();
  if (sv(n - 1) < 1e-3 * sv(0)) return false;  // headings too narrow
  const Eigen::VectorXd s = svd.solve(y);
  b = Vec3(s(0), s(1), sphere ? s(2) : 0.0);
  // The horizontal field must come out plausible (10..80 uT radius).
  const double r2 = s(n - 1) + (sphere ? b.squaredNorm() : b.head<2>().squaredNorm());
  if (!(r2 > 0) || std::sqrt(r2) < 5 || std::sqrt(r2) > 100) {
    b.setZero();
    return false;
  }
  return true;
}

struct Stats {
  SensorReport rep;
  Eigen::VectorXd sq;
  double nis_sum = 0;
  std::vector<double> accepted_t;
  int consecutive_rejects = 0;
  void Add(double t, const Eigen::VectorXd& r, double nis) {
    if (sq.size() == 0) sq = Eigen::VectorXd::Zero(r.size());
    rep.dof = static_cast<int>(r.size());
    if (nis >= 0) {
      ++rep.accepted;
      sq += r.cwiseAbs2();
      nis_sum += nis;
      accepted_t.push_back(t);
      consecutive_rejects = 0;
    } else {
      ++rep.rejected;
      ++consecutive_rejects;
    }
  }
};

}  // namespace

// ---------------------------------------------------------------- the run

Result<LocalizationResult> LocalizeLog(const std::string& log_path, const LocalizerOptions& o,
                                       const std::function<void(double)>& progress) {
  const auto wall0 = std::chrono::steady_clock::now();
  if (!(o.node_interval_s > 0 && o.node_interval_s <= 10) || !(o.mag_rate_hz > 0) ||
      !(o.align_s >= 0))
    return MakeError(
        ErrorCode::kInvalidArgument,
        "localizer options: node_interval_s in (0, 10], mag_rate_hz > 0, align_s >= 0");
  auto reader_r = LogReader::Open(log_path, {.skip_corrupt = o.skip_corrupt});
  if (!reader_r) return reader_r.error();
  LogReader& reader = **reader_r;
  const proto::LogHeader& h = reader.header();
  const mapping::SiteFrame site(
      {h.site().origin().lat_deg(), h.site().origin().lon_deg(), h.site().origin().height_m()});
  const double water_level_m = h.site().water_level_m();
  std::error_code ec;
  const double file_bytes = std::max<double>(1, std::filesystem::file_size(log_path, ec));

  LocalizationResult result;
  LocalizerReport& rep = result.report;
  // A header value, if it parses and is in [lo, hi]; else the fallback.
  auto meta = [&](const char* key, double fallback, double lo = -1e300, double hi = 1e300) {
    auto it = h.metadata().find(key);
    if (it == h.metadata().end()) return fallback;
    try {
      const double v = std::stod(it->second);
      return std::isfinite(v) && v >= lo && v <= hi ? v : fallback;
    } catch (...) {
      return fallback;
    }
  };
  rep.gravity_mps2 =
      o.gravity_mps2 > 0
          ? o.gravity_mps2
          : meta("gravity_mps2",
                 GeographicLib::NormalGravity::WGS84().SurfaceGravity(h.site().origin().lat_deg()),
                 9.7, 9.9);
  rep.water_density_kgpm3 = o.water_density_kgpm3 > 0
                                ? o.water_density_kgpm3
                                : meta("water_density_kgpm3", 1000, 990, 1050);
  rep.declination_rad =
      (std::isnan(o.declination_deg) ? meta("magnetic_declination_deg", 0, -180, 180)
                                     : o.declination_deg) *
      M_PI / 180;

  // Sources and their extrinsics.
  std::vector<std::string> names;
  std::vector<Extrinsic> extr;
  std::map<std::string, int> index;
  auto source_index = [&](const std::string& s) {
    auto [it, fresh] = index.try_emplace(s, static_cast<int>(names.size()));
    if (fresh) {
      names.push_back(s);
      Extrinsic e;
      for (const auto& x : h.extrinsics()) {
        if (x.sensor() != s) continue;
        e.t = ToVec(x.t_body_sensor_m());
        const Quat q(x.q_body_sensor().w(), x.q_body_sensor().x(), x.q_body_sensor().y(),
                     x.q_body_sensor().z());
        e.r = q.norm() > 0.5 ? q.normalized().toRotationMatrix() : Mat3::Identity();
        e.known = true;
      }
      extr.push_back(e);
    }
    return it->second;
  };

  // 1. Read the navigation records into memory (compact), and the scan times.
  std::vector<Event> ev;
  std::vector<Aux> aux;
  std::vector<SoundSpeedProfile> profiles;
  double t_latest = -INFINITY;
  proto::LogRecord r;
  for (;;) {
    auto more = reader.Next(r);
    if (!more) return more.error();
    if (!*more) break;
    if (progress && reader.records() % 4096 == 0)
      progress(0.7 * double(reader.offset()) / file_bytes);
    if (r.has_multibeam() || r.has_range_scan()) {
      result.scan_times.push_back(r.t());
      continue;
    }
    Event e;
    Aux ax;
    e.t = r.t();
    if (!std::isfinite(e.t)) continue;
    switch (r.payload_case()) {
      case proto::LogRecord::kImu: {
        e.kind = Kind::kImu;
        e.a = ToVec(r.imu().angular_rate_radps());
        e.b = ToVec(r.imu().specific_force_mps2());
        e.flag = r.imu().has_magnetic_field_ut();
        if (e.flag) e.c = ToVec(r.imu().magnetic_field_ut());
        break;
      }
      case proto::LogRecord::kDvl: {
        const auto& d = r.dvl();
        e.kind = Kind::kDvl;
        e.flag = d.valid() && d.track() == proto::Dvl::BOTTOM && d.has_v_dvl_mps();
        e.a = ToVec(d.v_dvl_mps());
        ax.cov = Cov3(d.velocity_cov_m2ps2(), o.dvl_sigma_floor_mps);
        e.s1 = d.sound_speed_mps();
        break;
      }
      case proto::LogRecord::kUsbl: {
        const auto& u = r.usbl();
        e.kind = Kind::kUsbl;
        ax.kind2 = u.kind();
        ax.cov = Cov3(u.cov_m2(), 0.0);
        e.s1 = u.sound_speed_mps();
        if (u.has_p_transceiver_target_m() && u.has_reference_geodetic() &&
            u.has_q_ned_transceiver()) {
          // Reference (transceiver or beacon) in NED, the relative vector, its frame.
          const auto& g = u.reference_geodetic();
          e.b = mapping::EnuToNed(site.ToEnu({g.lat_deg(), g.lon_deg(), g.height_m()}));
          e.a = ToVec(u.p_transceiver_target_m());
          const auto& q = u.q_ned_transceiver();
          ax.q = Quat(q.w(), q.x(), q.y(), q.z()).normalized();
          e.flag = true;
        } else if (u.has_target_geodetic()) {
          const auto& g = u.target_geodetic();
          e.b = mapping::EnuToNed(site.ToEnu({g.lat_deg(), g.lon_deg(), g.height_m()}));
          e.a.setZero();
          e.flag = false;  // already georeferenced
        } else {
          ax.kind2 = -1;  // unusable
        }
        break;
      }
      case proto::LogRecord::kPressure:
        e.kind = Kind::kPressure;
        e.s1 = r.pressure().pressure_pa();
        break;
      case proto::LogRecord::kGnss: {
        const auto& g = r.gnss();
        e.kind = Kind::kGnss;
        ax.kind2 = g.fix();
        const auto& p = g.position();
        e.a = mapping::EnuToNed(site.ToEnu({p.lat_deg(), p.lon_deg(), p.height_m()}));
        const Mat3 c_enu = Cov3(g.cov_enu_m2(), 0.01);
        ax.cov = mapping::R_enu_ned().transpose() * c_enu * mapping::R_enu_ned();
        e.flag = g.has_heading_rad();
        e.s1 = g.heading_rad();
        ax.s2 = g.has_heading_sigma_rad() ? g.heading_sigma_rad() : 0.01;
        break;
      }
      case proto::LogRecord::kSoundSpeedProfile: {
        const auto& s = r.sound_speed_profile();
        try {
          profiles.emplace_back(std::vector<double>(s.depth_m().begin(), s.depth_m().end()),
                                std::vector<double>(s.speed_mps().begin(), s.speed_mps().end()));
        } catch (const std::invalid_argument&) {
          continue;  // a malformed profile is not used
        }
        e.kind = Kind::kSvp;
        ax.kind2 = static_cast<int>(profiles.size()) - 1;
        break;
      }
      case proto::LogRecord::kSoundSpeed:
        e.kind = Kind::kSvs;
        e.s1 = r.sound_speed().speed_mps();
        break;
      default:
        continue;
    }
    e.source = source_index(r.source());
    if (e.t < t_latest) ++rep.out_of_order;
    t_latest = std::max(t_latest, e.t);
    if (e.kind != Kind::kImu) {
      e.aux = static_cast<int>(aux.size());
      aux.push_back(ax);
    }
    ev.push_back(e);
  }
  auto by_time = [](const Event& a, const Event& b) { return a.t < b.t; };
  if (!std::is_sorted(ev.begin(), ev.end(), by_time))
    std::stable_sort(ev.begin(), ev.end(), by_time);
  std::sort(result.scan_times.begin(), result.scan_times.end());

  // Dual-antenna heading is reported as its own sensor, "<gnss source>.heading".
  std::map<int, int> heading_source;
  for (const Event& e : ev)
    if (e.kind == Kind::kGnss && e.flag && !heading_source.count(e.source))
      heading_source[e.source] = source_index(names[e.source] + ".heading");
  // Magnetometer heading updates likewise, as "<imu source>.mag".
  std::map<int, int> mag_source;
  for (const Event& e : ev)
    if (e.kind == Kind::kImu && e.flag && !mag_source.count(e.source))
      mag_source[e.source] = source_index(names[e.source] + ".mag");
  std::vector<Stats> stats(names.size());
  for (const Event& e : ev) ++stats[e.source].rep.records;
  const auto first_imu =
      std::find_if(ev.begin(), ev.end(), [](const Event& e) { return e.kind == Kind::kImu; });
  if (first_imu == ev.end())
    return MakeError(ErrorCode::kInvalidArgument, log_path + ": no IMU records to localize with");
  const Extrinsic& imu_x = extr[first_imu->source];
  const Mat3 R_body_imu = imu_x.r;

  // 2. Magnetometer hard iron (offline: from every sample of the run).
  std::vector<Vec3> mags;
  bool gnss_heading = false;
  for (const Event& e : ev) {
    if (e.kind == Kind::kImu && e.flag) mags.push_back(R_body_imu * e.c);
    if (e.kind == Kind::kGnss && e.flag) gnss_heading = true;
  }
  if (!mags.empty()) FitHardIron(mags, rep.hard_iron_ut);

  // 3. Static alignment over the first align_s of IMU data.
  const double t_imu0 = first_imu->t, t_align_end = t_imu0 + o.align_s;
  Vec3 f_mean = Vec3::Zero(), m_mean = Vec3::Zero();
  int nf = 0, nm = 0;
  std::optional<double> heading_gnss;
  for (const Event& e : ev) {
    if (e.t > t_align_end) break;
    if (e.kind == Kind::kImu) {
      f_mean += R_body_imu * e.b, ++nf;
      if (e.flag) m_mean += R_body_imu * e.c - rep.hard_iron_ut, ++nm;
    } else if (e.kind == Kind::kGnss && e.flag && !heading_gnss) {
      heading_gnss = e.s1;
    }
  }
  f_mean /= std::max(1, nf);
  const double g = rep.gravity_mps2;
  const double roll = std::atan2(-f_mean.y(), -f_mean.z());
  const double pitch = std::atan2(f_mean.x(), std::hypot(f_mean.y(), f_mean.z()));
  double heading = 0, heading_sigma = M_PI;
  if (heading_gnss) {
    heading = *heading_gnss;
    heading_sigma = 0.02;
    rep.heading_source = "gnss";
  } else if (nm > 0) {
    m_mean /= nm;
    const Mat3 level =
        (Eigen::AngleAxisd(pitch, Vec3::UnitY()) * Eigen::AngleAxisd(roll, Vec3::UnitX()))
            .toRotationMatrix();
    const Vec3 ml = level * m_mean;
    heading = rep.declination_rad - std::atan2(ml.y(), ml.x());
    heading_sigma = 0.1;
    rep.heading_source = "magnetometer";
  } else {
    rep.heading_source = "none";
  }
  rep.init_roll_rad = roll;
  rep.init_pitch_rad = pitch;
  rep.init_heading_rad = WrapPi(heading);

  Eskf f;
  f.g_ned = Vec3(0, 0, g);
  f.q_acc = o.accel_vrw_mps_per_sqrt_s * o.accel_vrw_mps_per_sqrt_s;
  f.q_gyro = o.gyro_arw_rad_per_sqrt_s * o.gyro_arw_rad_per_sqrt_s;
  f.q_ba = o.accel_bias_rw_mps2_per_sqrt_s * o.accel_bias_rw_mps2_per_sqrt_s;
  f.q_bg = o.gyro_bias_rw_radps_per_sqrt_s * o.gyro_bias_rw_radps_per_sqrt_s;
  f.x.q = mapping::QuatFromRollPitchYaw(roll, pitch, heading);
  // Accelerometer bias along gravity from the magnitude of the mean specific force.
  if (nf > 0) f.x.ba = (f_mean.norm() - g) * f_mean.normalized();

  const double p_chi = std::clamp(o.gate_probability, 0.5, 0.999999);
  // Gate thresholds per source and measurement dimension: the chi-square quantile.
  std::vector<std::array<double, 4>> gate(names.size());
  for (size_t src = 0; src < names.size(); ++src) {
    double p = p_chi;
    if (auto it = o.gate_probability_by_source.find(names[src]);
        it != o.gate_probability_by_source.end())
      p = std::clamp(it->second, 0.5, 0.999999);
    for (int k = 1; k <= 3; ++k)
      gate[src][k] = boost::math::quantile(boost::math::chi_squared(k), p);
  }

  // 4. Forward filter.
  std::vector<Node> nodes;
  std::vector<Prediction> predictions;  // parallel to nodes when smoothing
  {
    // Capped: one bad timestamp must not ask for the memory of a century of nodes.
    const double span = std::clamp(ev.back().t - ev.front().t, 0.0, 86400.0);
    nodes.reserve(std::min<size_t>(static_cast<size_t>(span / o.node_interval_s * 1.5) + 16,
                                   size_t{1} << 20));
  }
  if (o.smooth) predictions.reserve(nodes.capacity());
  bool started = false;
  double t_cur = 0, t_node = 0;
  Vec3 w_last = Vec3::Zero(), f_last = Vec3::Zero();
  double imu_dt_nominal = 0;
  double c_svs = 0;  // latest sound speed at the transducer
  int profile = -1;
  double mag_next_t = -INFINITY;
  double last_gnss_heading_t = -INFINITY;  // magnetometer heading only without it
  double zupt_next_t = -INFINITY;
  const double pressure_sigma_pa = o.pressure_sigma_pa > 0 ? o.pressure_sigma_pa : 300.0;

  auto new_node = [&]() {
    if (!nodes.empty() && !f.propagated) return;  // same state as the last node
    nodes.push_back({t_cur, f.x, f.P});
    if (o.smooth) predictions.push_back({f.x, f.P, f.phi});
    f.phi.setIdentity();
    f.propagated = false;
    t_node = t_cur;
  };
  auto after_update = [&]() {
    nodes.back().x = f.x;
    nodes.back().P = f.P;
  };
  // Brings the filter to time t with the last IMU sample held.
  auto advance_to = [&](double t) {
    if (t > t_cur) {
      f.Propagate(t - t_cur, w_last, f_last);
      t_cur = t;
    }
  };
  // A gated update at the current time: node, update, stats.
  auto apply = [&](auto r, auto H, auto R, int source, double t) {
    new_node();
    constexpr int M = decltype(r)::RowsAtCompileTime;
    Stats& st = stats[source];
    double thr = gate[source][M];
    // Re-acquire after a long refusal (the filter, not the sensor, may be wrong), with a
    // wide but finite gate: a non-finite or absurd innovation never gets in.
    if (st.consecutive_rejects >= 10) thr = 100 * thr;
    const double nis = f.Update<M>(r, H, R, thr);
    st.Add(t, r, nis);
    if (nis >= 0) after_update();
  };

  auto start_filter = [&](const Vec3& p_fix_ned, const Mat3& cov, const Vec3& lever_body,
                          double t) {
    f.x.p = p_fix_ned - f.x.q.toRotationMatrix() * lever_body;
    f.P.setZero();
    f.P.block<3, 3>(kP, kP) = cov + Mat3::Identity() * 0.01;
    const double sv = t <= t_align_end ? 0.1 : 1.0;
    f.P.block<3, 3>(kV, kV) = Mat3::Identity() * sv * sv;
    f.P(kTh + 0, kTh + 0) = f.P(kTh + 1, kTh + 1) = std::pow(0.01, 2);
    f.P(kTh + 2, kTh + 2) = heading_sigma * heading_sigma;
    f.P.block<3, 3>(kBa, kBa) = Mat3::Identity() * std::pow(o.accel_bias_sigma0_mps2, 2);
    f.P.block<3, 3>(kBg, kBg) = Mat3::Identity() * std::pow(o.gyro_bias_sigma0_radps, 2);
    t_cur = t;
    started = true;
    rep.t0 = t;
    f.phi.setIdentity();
    f.propagated = true;
    new_node();
  };

  // The raw fixes as body-origin positions (the lever arm through the current attitude).
  auto add_fix = [&](double t, const Vec3& p_ned, const Mat3& cov_ned) {
    PoseWithCov p;
    p.t = t;
    p.pose.p_map = mapping::NedToEnu(p_ned);
    p.pose.q_map_body = mapping::NedToEnu(f.x.q);
    p.cov.block<3, 3>(0, 0) = mapping::R_enu_ned() * cov_ned * mapping::R_enu_ned().transpose();
    result.fixes.push_back(p);
  };
  const size_t n_ev = ev.size();
  for (size_t i = 0; i < n_ev; ++i) {
    const Event& e = ev[i];
    if (progress && i % 65536 == 0) progress(0.7 + 0.25 * double(i) / double(n_ev));
    const Extrinsic& x = extr[e.source];
    Stats& st = stats[e.source];
    static const Aux kNoAux;
    const Aux& ax = e.aux >= 0 ? aux[e.aux] : kNoAux;
    if (e.kind == Kind::kSvp) {
      profile = ax.kind2;
      continue;
    }
    if (e.kind == Kind::kSvs) {
      if (e.s1 > 1000 && e.s1 < 2000) c_svs = e.s1;
      continue;
    }
    if (e.kind == Kind::kImu) {
      const Vec3 w = R_body_imu * e.a, fb = R_body_imu * e.b;
      if (started) {
        const double dt = e.t - t_cur;
        if (imu_dt_nominal > 0 && dt > 5 * imu_dt_nominal) ++rep.imu_gaps;
        if (dt > 0) {
          f.Propagate(dt, w, fb);
          t_cur = e.t;
        }
        if (t_cur - t_node >= o.node_interval_s - 1e-9) new_node();
        // Zero-velocity updates while the vehicle holds still for the alignment.
        if (e.t <= t_align_end && e.t >= zupt_next_t) {
          zupt_next_t = e.t + 0.1;
          Eigen::Matrix<double, 3, 15> H = Eigen::Matrix<double, 3, 15>::Zero();
          H.block<3, 3>(0, kV).setIdentity();
          const Mat3 R = Mat3::Identity() * o.zupt_sigma_mps * o.zupt_sigma_mps;
          new_node();
          if (f.Update<3>(-f.x.v, H, R, INFINITY) >= 0) after_update();
        }
        // Magnetometer heading (when no GNSS heading), decimated.
        if (e.flag && !(gnss_heading && e.t - last_gnss_heading_t < 5.0) && e.t >= mag_next_t) {
          mag_next_t = e.t + 1.0 / o.mag_rate_hz;
          const Mat3 Rnb = f.x.q.toRotationMatrix();
          const double yaw = Yaw(Rnb);
          const Mat3 level = Eigen::AngleAxisd(-yaw, Vec3::UnitZ()).toRotationMatrix() * Rnb;
          const Vec3 ml = level * (R_body_imu * e.c - rep.hard_iron_ut);
          const double z = rep.declination_rad - std::atan2(ml.y(), ml.x());
          Eigen::Matrix<double, 1, 1> res(WrapPi(z - yaw));
          Eigen::Matrix<double, 1, 15> H = Eigen::Matrix<double, 1, 15>::Zero();
          H.block<1, 3>(0, kTh) = YawJacobianLocal(Rnb);
          Eigen::Matrix<double, 1, 1> R(o.mag_sigma_rad * o.mag_sigma_rad);
          const int ms = mag_source[e.source];
          ++stats[ms].rep.records;
          apply(res, H, R, ms, e.t);
        }
      }
      if (imu_dt_nominal == 0 && e.t > t_imu0) imu_dt_nominal = e.t - t_imu0;
      w_last = w;
      f_last = fb;
      ++rep.imu_samples;
      continue;
    }
    // Position fixes may start the filter; everything else waits for it.
    const bool is_fix = (e.kind == Kind::kUsbl && ax.kind2 >= 0) ||
                        (e.kind == Kind::kGnss && ax.kind2 != proto::Gnss::NO_FIX);
    if (!started) {
      if (!is_fix || e.t < t_imu0) {
        ++st.rep.unusable;
        continue;
      }
      if (e.kind == Kind::kGnss) {
        start_filter(e.a, ax.cov, x.t, e.t);
      } else {
        // Raw USBL without compensation for the start; later fixes are compensated.
        const Vec3 p = e.flag ? Vec3(e.b + ax.q * e.a) : e.b;
        const Mat3 c =
            e.flag ? Mat3(ax.q.toRotationMatrix() * ax.cov * ax.q.toRotationMatrix().transpose())
                   : ax.cov;
        if (ax.kind2 == proto::Usbl::INVERTED_USBL) {
          ++st.rep.unusable;
          continue;
        }
        start_filter(p, c, x.t, e.t);
      }
      st.Add(e.t, Eigen::VectorXd::Zero(3), 0.0);
      continue;
    }
    advance_to(e.t);
    const Mat3 Rnb = f.x.q.toRotationMatrix();
    switch (e.kind) {
      case Kind::kUsbl: {
        if (ax.kind2 < 0) {
          ++st.rep.unusable;
          break;
        }
        Vec3 z, lever = x.t;
        Mat3 R = ax.cov;
        if (e.flag) {
          // Sound speed compensation: scale the range by the profile's mean speed over
          // the path against the speed the system used.
          double scale = 1;
          if (profile >= 0 && e.s1 > 0) {
            const double d_ref = e.b.z() + water_level_m;
            const double d_tgt = f.x.p.z() + water_level_m;
            // Travel time is the integral of ds / c: the path's speed is the harmonic mean.
            double slowness = 0;
            for (int k = 0; k < 16; ++k)
              slowness += 1 / profiles[profile].SpeedAt(d_ref + (k + 0.5) / 16 * (d_tgt - d_ref));
            scale = 16 / slowness / e.s1;
          }
          const Mat3 Rq = ax.q.toRotationMatrix();
          if (ax.kind2 == proto::Usbl::INVERTED_USBL) {
            // Transceiver on the vehicle, fixed beacon at the reference: the beacon is at
            // p + R_nb (t_trx + R_body_trx * rel).
            z = e.b;
            lever = x.t + x.r * (scale * e.a);
            R = Rnb * x.r * ax.cov * x.r.transpose() * Rnb.transpose() * scale * scale;
          } else {
            z = e.b + Rq * (scale * e.a);
            R = Rq * ax.cov * Rq.transpose() * scale * scale;
          }
        } else {
          z = e.b;
        }
        R += Mat3::Identity() * o.usbl_sigma_floor_m * o.usbl_sigma_floor_m;
        add_fix(e.t, z - Rnb * lever, R);
        const Vec3 res = z - (f.x.p + Rnb * lever);
        Eigen::Matrix<double, 3, 15> H = Eigen::Matrix<double, 3, 15>::Zero();
        H.block<3, 3>(0, kP).setIdentity();
        H.block<3, 3>(0, kTh) = -Rnb * Skew(lever);
        apply(res, H, R, e.source, e.t);
        break;
      }
      case Kind::kGnss: {
        if (ax.kind2 == proto::Gnss::NO_FIX) {
          ++st.rep.unusable;
          break;
        }
        add_fix(e.t, e.a - Rnb * x.t, ax.cov);
        const Vec3 res = e.a - (f.x.p + Rnb * x.t);
        Eigen::Matrix<double, 3, 15> H = Eigen::Matrix<double, 3, 15>::Zero();
        H.block<3, 3>(0, kP).setIdentity();
        H.block<3, 3>(0, kTh) = -Rnb * Skew(x.t);
        apply(res, H, Mat3(ax.cov), e.source, e.t);
        if (e.flag) {
          // Dual-antenna heading: the heading of the body x axis (antenna baseline
          // along x assumed).
          const int hs = heading_source[e.source];
          ++stats[hs].rep.records;
          const Mat3 Rn = f.x.q.toRotationMatrix();
          Eigen::Matrix<double, 1, 1> hr(WrapPi(e.s1 - Yaw(Rn)));
          Eigen::Matrix<double, 1, 15> Hh = Eigen::Matrix<double, 1, 15>::Zero();
          Hh.block<1, 3>(0, kTh) = YawJacobianLocal(Rn);
          Eigen::Matrix<double, 1, 1> Rh(std::max(ax.s2, 1e-3) * std::max(ax.s2, 1e-3));
          apply(hr, Hh, Rh, hs, e.t);
          last_gnss_heading_t = e.t;
        }
        break;
      }
      case Kind::kDvl: {
        if (!e.flag) {
          ++st.rep.unusable;
          break;
        }
        // Doppler velocity scales with the sound speed at the transducer.
        const double scale = (c_svs > 0 && e.s1 > 0) ? c_svs / e.s1 : 1.0;
        const Vec3 z = scale * e.a;
        const Vec3 u = Rnb.transpose() * f.x.v;
        const Vec3 w = w_last - f.x.bg;
        const Mat3 Rdb = x.r.transpose();
        const Vec3 res = z - Rdb * (u + w.cross(x.t));
        Eigen::Matrix<double, 3, 15> H = Eigen::Matrix<double, 3, 15>::Zero();
        H.block<3, 3>(0, kV) = Rdb * Rnb.transpose();
        H.block<3, 3>(0, kTh) = Rdb * Skew(u);
        H.block<3, 3>(0, kBg) = Rdb * Skew(x.t);
        apply(res, H, Mat3(ax.cov * scale * scale), e.source, e.t);
        break;
      }
      case Kind::kPressure: {
        if (!(e.s1 > 0)) {
          ++st.rep.unusable;
          break;
        }
        const double depth = (e.s1 - o.atmosphere_pa) / (rep.water_density_kgpm3 * g);
        const double z_ned = depth - water_level_m;
        const Vec3 lever = Rnb * x.t;
        Eigen::Matrix<double, 1, 1> res(z_ned - (f.x.p.z() + lever.z()));
        Eigen::Matrix<double, 1, 15> H = Eigen::Matrix<double, 1, 15>::Zero();
        H(0, kP + 2) = 1;
        H.block<1, 3>(0, kTh) = (-Rnb * Skew(x.t)).row(2);
        const double s = pressure_sigma_pa / (rep.water_density_kgpm3 * g);
        Eigen::Matrix<double, 1, 1> R(s * s);
        apply(res, H, R, e.source, e.t);
        break;
      }
      default:
        break;
    }
  }
  if (!started)
    return MakeError(ErrorCode::kInvalidArgument,
                     log_path + ": no usable position fix (GNSS or USBL) to start from");
  rep.t1 = t_cur;
  if (f.propagated) new_node();
  rep.accel_bias_mps2 = f.x.ba;
  rep.gyro_bias_radps = f.x.bg;

  // 5. Rauch-Tung-Striebel smoother over the nodes.
  if (o.smooth && nodes.size() > 1) {
    for (size_t k = nodes.size() - 1; k-- > 0;) {
      Node& a = nodes[k];
      const Node& b = nodes[k + 1];
      const Prediction& bp = predictions[k + 1];
      const Mat15 PhiP = bp.phi * a.P;  // Phi P_k|k
      const Mat15 C = bp.P_pred.ldlt().solve(PhiP).transpose();
      const Vec15 d = Minus(b.x, bp.x_pred);
      a.x = Plus(a.x, C * d);
      a.P = a.P + C * (b.P - bp.P_pred) * C.transpose();
      a.P = 0.5 * (a.P + a.P.transpose()).eval();
    }
    rep.smoothed = true;
  }
  if (progress) progress(0.98);

  // 6. Output in the map frame.
  result.nodes.reserve(nodes.size());
  const Mat3& Ren = mapping::R_enu_ned();
  for (const Node& n : nodes) {
    PoseWithCov p;
    p.t = n.t;
    p.pose.p_map = mapping::NedToEnu(n.x.p);
    p.pose.q_map_body = mapping::NedToEnu(n.x.q);
    Eigen::Matrix<double, 6, 6> J = Eigen::Matrix<double, 6, 6>::Zero();
    J.block<3, 3>(0, 0) = Ren;
    J.block<3, 3>(3, 3) = Ren * n.x.q.toRotationMatrix();
    Eigen::Matrix<double, 6, 6> Pk;
    Pk << n.P.block<3, 3>(kP, kP), n.P.block<3, 3>(kP, kTh), n.P.block<3, 3>(kTh, kP),
        n.P.block<3, 3>(kTh, kTh);
    p.cov = J * Pk * J.transpose();
    if (!result.nodes.empty() && p.t <= result.nodes.back().t) {
      result.nodes.back() = p;
      continue;
    }
    result.nodes.push_back(p);
  }
  rep.nodes = result.nodes.size();

  // 7. Per-sensor report.
  for (size_t s = 0; s < names.size(); ++s) {
    Stats& st = stats[s];
    SensorReport sr = st.rep;
    if (sr.accepted > 0) {
      sr.nis_mean = st.nis_sum / double(sr.accepted);
      sr.innovation_rms = (st.sq / double(sr.accepted)).cwiseSqrt();
    }
    if (st.accepted_t.size() > 2) {
      std::vector<double> dts;
      for (size_t i = 1; i < st.accepted_t.size(); ++i)
        dts.push_back(st.accepted_t[i] - st.accepted_t[i - 1]);
      std::vector<double> sorted = dts;
      std::nth_element(sorted.begin(), sorted.begin() + sorted.size() / 2, sorted.end());
      const double limit = std::max(2.0, 5 * sorted[sorted.size() / 2]);
      for (size_t i = 0; i < dts.size(); ++i)
        if (dts[i] > limit) sr.gaps.emplace_back(st.accepted_t[i], st.accepted_t[i + 1]);
    }
    if (sr.records == 0 && sr.accepted == 0) continue;
    rep.sensors[names[s]] = std::move(sr);
  }
  rep.seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - wall0).count();
  if (progress) progress(1.0);
  return result;
}

}  // namespace strata::ingest
