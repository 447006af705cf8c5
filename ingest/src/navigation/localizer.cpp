// LocalizeLog by its steps; the steps up to the filter and after it. The static alignment
// and the forward filter are in localizer_filter.cpp, the filter's updates in
// localizer_updates.cpp, what they share in localizer_steps.h.
#include "strata/ingest/localizer.h"

#include <GeographicLib/NormalGravity.hpp>
#include <algorithm>
#include <chrono>
#include <cmath>
#include <filesystem>

#include "strata/ingest/log_reader.h"
#include "strata/ingest/sound_speed.h"
#include "strata/mapping/frames.h"
#include "strata/mapping/site_frame.h"

#include "eskf.h"
#include "localizer_steps.h"

namespace strata::ingest {
namespace localizer_detail {

namespace {

using namespace eskf;  // NOLINT(google-build-using-namespace): the filter core, internal

Vec3 ToVec(const proto::Vector3& v) { return {v.x(), v.y(), v.z()}; }

// ---------------------------------------------------------------- environment

/// A header metadata value, if it parses and is in [lo, hi]; else the fallback.
double HeaderValue(const proto::LogHeader& h, const char* key, double fallback, double lo = -1e300,
                   double hi = 1e300) {
  auto it = h.metadata().find(key);
  if (it == h.metadata().end()) return fallback;
  try {
    const double v = std::stod(it->second);
    return std::isfinite(v) && v >= lo && v <= hi ? v : fallback;
  } catch (...) {
    return fallback;
  }
}

/// Gravity, water density and magnetic declination into the report: each from the options
/// when set, else from the log header's metadata when plausible, else the default (WGS84
/// normal gravity at the site, fresh water, no declination).
void SetEnvironment(const proto::LogHeader& h, const LocalizerOptions& o, LocalizerReport& rep) {
  rep.gravity_mps2 =
      o.gravity_mps2 > 0
          ? o.gravity_mps2
          : HeaderValue(
                h, "gravity_mps2",
                GeographicLib::NormalGravity::WGS84().SurfaceGravity(h.site().origin().lat_deg()),
                9.7, 9.9);
  rep.water_density_kgpm3 = o.water_density_kgpm3 > 0
                                ? o.water_density_kgpm3
                                : HeaderValue(h, "water_density_kgpm3", 1000, 990, 1050);
  rep.declination_rad =
      (std::isnan(o.declination_deg) ? HeaderValue(h, "magnetic_declination_deg", 0, -180, 180)
                                     : o.declination_deg) *
      M_PI / 180;
}

// ---------------------------------------------------------------- reading

Mat3 Cov3(const proto::Covariance3& c, double floor_sigma) {
  Mat3 m = Mat3::Zero();
  if (c.m_size() == 9) {
    for (int i = 0; i < 9; ++i) m(i / 3, i % 3) = c.m(i);
  }
  m = 0.5 * (m + m.transpose()).eval();
  for (int i = 0; i < 3; ++i) m(i, i) = std::max(m(i, i), 0.0) + floor_sigma * floor_sigma;
  return m;
}

/// A USBL record's fields: the reference (transceiver or beacon) in NED with the relative
/// vector and its frame, or an already georeferenced target; else unusable (kind2 = -1).
void DecodeUsbl(const proto::Usbl& u, const mapping::SiteFrame& site, Event& e, Aux& ax) {
  e.kind = Kind::kUsbl;
  ax.kind2 = u.kind();
  ax.cov = Cov3(u.cov_m2(), 0.0);
  e.s1 = u.sound_speed_mps();
  if (u.has_p_transceiver_target_m() && u.has_reference_geodetic() && u.has_q_ned_transceiver()) {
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
}

/// A navigation record as an event and its aid's extra fields (a sound speed profile goes to
/// `profiles`, the event naming it). False for a record the localizer does not use: a
/// non-finite time, a malformed profile, another payload.
bool Decode(const proto::LogRecord& r, const mapping::SiteFrame& site, const LocalizerOptions& o,
            std::vector<SoundSpeedProfile>& profiles, Event& e, Aux& ax) {
  e.t = r.t();
  if (!std::isfinite(e.t)) return false;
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
    case proto::LogRecord::kUsbl:
      DecodeUsbl(r.usbl(), site, e, ax);
      break;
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
        return false;  // a malformed profile is not used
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
      return false;
  }
  return true;
}

/// Step 1: the log's navigation records into `nav` (compact, positions in the site's NED;
/// records out of time order are counted in the report and sorted in), their sources into
/// `src`, the scan records' times into result.scan_times (sorted). `progress` gets up to 0.7 of the
/// whole, by file offset.
Result<void> ReadNavigation(LogReader& reader, const mapping::SiteFrame& site,
                            const LocalizerOptions& o, double file_bytes,
                            const std::function<void(double)>& progress, Sources& src,
                            NavRecords& nav, LocalizationResult& result) {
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
    if (!Decode(r, site, o, nav.profiles, e, ax)) continue;
    e.source = src.Index(r.source());
    if (e.t < t_latest) ++result.report.out_of_order;
    t_latest = std::max(t_latest, e.t);
    if (e.kind != Kind::kImu) {
      e.aux = static_cast<int>(nav.aux.size());
      nav.aux.push_back(ax);
    }
    nav.ev.push_back(e);
  }
  auto by_time = [](const Event& a, const Event& b) { return a.t < b.t; };
  if (!std::is_sorted(nav.ev.begin(), nav.ev.end(), by_time))
    std::stable_sort(nav.ev.begin(), nav.ev.end(), by_time);
  std::sort(result.scan_times.begin(), result.scan_times.end());
  return {};
}

/// The sources of updates made from other sources' records: dual-antenna heading is
/// reported as its own sensor, "<gnss source>.heading", magnetometer heading likewise as
/// "<imu source>.mag". Then, every source known, the statistics with their record counts.
void DeriveSources(const std::vector<Event>& ev, Sources& src) {
  for (const Event& e : ev)
    if (e.kind == Kind::kGnss && e.flag && !src.heading.count(e.source))
      src.heading[e.source] = src.Index(src.names[e.source] + ".heading");
  for (const Event& e : ev)
    if (e.kind == Kind::kImu && e.flag && !src.mag.count(e.source))
      src.mag[e.source] = src.Index(src.names[e.source] + ".mag");
  src.stats.resize(src.names.size());
  for (const Event& e : ev) ++src.stats[e.source].rep.records;
}

// ---------------------------------------------------------------- after the filter

/// Step 5: the Rauch-Tung-Striebel smoother, backward over the nodes: each node's state and
/// covariance corrected by the (smoothed) next node through the prediction into it.
void SmoothRts(std::vector<Node>& nodes, const std::vector<Prediction>& predictions) {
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
}

/// Step 6: the nodes as map-frame (ENU) body poses with their pose covariance, appended to
/// `out`; a node no later than the pose before it replaces that pose.
void ToMapFrame(const std::vector<Node>& nodes, std::vector<PoseWithCov>& out) {
  out.reserve(nodes.size());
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
    if (!out.empty() && p.t <= out.back().t) {
      out.back() = p;
      continue;
    }
    out.push_back(p);
  }
}

/// Step 7: the per-sensor report, from each source's statistics: mean NIS, innovation RMS,
/// the gaps between accepted updates (longer than 5x the median spacing and 2 s). A source
/// with neither records nor accepted updates is left out.
void ReportSensors(const Sources& src, LocalizerReport& rep) {
  for (size_t s = 0; s < src.names.size(); ++s) {
    const Stats& st = src.stats[s];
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
    rep.sensors[src.names[s]] = std::move(sr);
  }
}

}  // namespace

int Sources::Index(const std::string& s) {
  auto [it, fresh] = index.try_emplace(s, static_cast<int>(names.size()));
  if (fresh) {
    names.push_back(s);
    Extrinsic e;
    for (const auto& x : header.extrinsics()) {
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
}

}  // namespace localizer_detail

// ---------------------------------------------------------------- the run

Result<LocalizationResult> LocalizeLog(const std::string& log_path, const LocalizerOptions& o,
                                       const std::function<void(double)>& progress) {
  using namespace localizer_detail;  // NOLINT(google-build-using-namespace): the steps
  const auto wall0 = std::chrono::steady_clock::now();
  if (std::string why; !o.IsValid(&why))
    return MakeError(ErrorCode::kInvalidArgument, "localizer options: " + why);
  auto reader_r = LogReader::Open(log_path, {.skip_corrupt = o.skip_corrupt});
  if (!reader_r) return reader_r.error();
  LogReader& reader = **reader_r;
  const proto::LogHeader& h = reader.header();
  const mapping::SiteFrame site(
      {h.site().origin().lat_deg(), h.site().origin().lon_deg(), h.site().origin().height_m()});
  std::error_code ec;
  const double file_bytes = std::max<double>(1, std::filesystem::file_size(log_path, ec));
  LocalizationResult result;
  LocalizerReport& rep = result.report;
  SetEnvironment(h, o, rep);

  // 1. The navigation records into memory (compact), their sources, the scan times.
  Sources src(h);
  NavRecords nav;
  if (auto read = ReadNavigation(reader, site, o, file_bytes, progress, src, nav, result); !read)
    return read.error();
  DeriveSources(nav.ev, src);
  const auto first_imu = std::find_if(nav.ev.begin(), nav.ev.end(),
                                      [](const Event& e) { return e.kind == Kind::kImu; });
  if (first_imu == nav.ev.end())
    return MakeError(ErrorCode::kInvalidArgument, log_path + ": no IMU records to localize with");
  const Mat3 R_body_imu = src.extr[first_imu->source].r;

  // 2. Magnetometer hard iron; 3. static alignment.
  const bool gnss_heading = FitMagnetometer(nav.ev, R_body_imu, rep);
  const Alignment al = AlignStatic(nav.ev, R_body_imu, first_imu->t, o, rep);

  // 4. Forward filter.
  ForwardPass fwd(o, nav, src, al, gnss_heading, h.site().water_level_m(), result);
  fwd.Run(progress);
  if (!fwd.started)
    return MakeError(ErrorCode::kInvalidArgument,
                     log_path + ": no usable position fix (GNSS or USBL) to start from");
  fwd.Finish();

  // 5. Rauch-Tung-Striebel smoother over the nodes.
  if (o.smooth && fwd.nodes.size() > 1) {
    SmoothRts(fwd.nodes, fwd.predictions);
    rep.smoothed = true;
  }
  if (progress) progress(0.98);

  // 6. Output in the map frame; 7. per-sensor report.
  ToMapFrame(fwd.nodes, result.nodes);
  rep.nodes = result.nodes.size();
  ReportSensors(src, rep);
  rep.seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - wall0).count();
  if (progress) progress(1.0);
  return result;
}

}  // namespace strata::ingest
