// The localizer's static alignment and its forward filter: the event loop, the IMU
// prediction, the nodes, the start at the first position fix (localizer_steps.h).
#include <Eigen/SVD>
#include <algorithm>
#include <array>
#include <boost/math/distributions/chi_squared.hpp>
#include <cmath>
#include <optional>

#include "strata/log.pb.h"
#include "strata/mapping/frames.h"

#include "eskf.h"
#include "localizer_steps.h"

namespace strata::ingest::localizer_detail {
namespace {

using namespace eskf;  // NOLINT(google-build-using-namespace): the filter core, internal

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

/// The filter at the alignment: the IMU noise densities from the options, the attitude
/// from the alignment, the accelerometer bias along gravity from the magnitude of the mean
/// specific force.
Eskf InitialFilter(const Alignment& al, const LocalizerOptions& o, double g) {
  Eskf f;
  f.g_ned = Vec3(0, 0, g);
  f.q_acc = o.accel_vrw_mps_per_sqrt_s * o.accel_vrw_mps_per_sqrt_s;
  f.q_gyro = o.gyro_arw_rad_per_sqrt_s * o.gyro_arw_rad_per_sqrt_s;
  f.q_ba = o.accel_bias_rw_mps2_per_sqrt_s * o.accel_bias_rw_mps2_per_sqrt_s;
  f.q_bg = o.gyro_bias_rw_radps_per_sqrt_s * o.gyro_bias_rw_radps_per_sqrt_s;
  f.x.q = mapping::QuatFromRollPitchYaw(al.roll, al.pitch, al.heading);
  // Accelerometer bias along gravity from the magnitude of the mean specific force.
  if (al.nf > 0) f.x.ba = (al.f_mean.norm() - g) * al.f_mean.normalized();
  return f;
}

/// Gate thresholds per source and measurement dimension (1..3): the chi-square quantile of
/// the gate probability, the source's own if the options have one, clamped to [0.5, 1).
std::vector<std::array<double, 4>> GateThresholds(const std::vector<std::string>& names,
                                                  const LocalizerOptions& o) {
  const double p_chi = std::clamp(o.gate_probability, 0.5, 0.999999);
  std::vector<std::array<double, 4>> gate(names.size());
  for (size_t src = 0; src < names.size(); ++src) {
    double p = p_chi;
    if (auto it = o.gate_probability_by_source.find(names[src]);
        it != o.gate_probability_by_source.end())
      p = std::clamp(it->second, 0.5, 0.999999);
    for (int k = 1; k <= 3; ++k)
      gate[src][k] = boost::math::quantile(boost::math::chi_squared(k), p);
  }
  return gate;
}

}  // namespace

// ---------------------------------------------------------------- alignment

bool FitMagnetometer(const std::vector<Event>& ev, const Mat3& R_body_imu, LocalizerReport& rep) {
  std::vector<Vec3> mags;
  bool gnss_heading = false;
  for (const Event& e : ev) {
    if (e.kind == Kind::kImu && e.flag) mags.push_back(R_body_imu * e.c);
    if (e.kind == Kind::kGnss && e.flag) gnss_heading = true;
  }
  if (!mags.empty()) FitHardIron(mags, rep.hard_iron_ut);
  return gnss_heading;
}

Alignment AlignStatic(const std::vector<Event>& ev, const Mat3& R_body_imu, double t_imu0,
                      const LocalizerOptions& o, LocalizerReport& rep) {
  const double t_align_end = t_imu0 + o.align_s;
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

  Alignment al;
  al.R_body_imu = R_body_imu;
  al.t_imu0 = t_imu0;
  al.t_align_end = t_align_end;
  al.f_mean = f_mean;
  al.nf = nf;
  al.roll = roll;
  al.pitch = pitch;
  al.heading = heading;
  al.heading_sigma = heading_sigma;
  return al;
}

// ---------------------------------------------------------------- forward filter

ForwardPass::ForwardPass(const LocalizerOptions& o, const NavRecords& nav, Sources& src,
                         const Alignment& al, bool gnss_heading, double water_level_m,
                         LocalizationResult& result)
    : o(o),
      nav(nav),
      src(src),
      al(al),
      gnss_heading(gnss_heading),
      water_level_m(water_level_m),
      g(result.report.gravity_mps2),
      pressure_sigma_pa(o.pressure_sigma_pa > 0 ? o.pressure_sigma_pa : 300.0),
      rep(result.report),
      fixes(result.fixes),
      f(InitialFilter(al, o, g)),
      gate(GateThresholds(src.names, o)) {
  // Capped: one bad timestamp must not ask for the memory of a century of nodes.
  const double span = std::clamp(nav.ev.back().t - nav.ev.front().t, 0.0, 86400.0);
  nodes.reserve(
      std::min<size_t>(static_cast<size_t>(span / o.node_interval_s * 1.5) + 16, size_t{1} << 20));
  if (o.smooth) predictions.reserve(nodes.capacity());
}

void ForwardPass::Run(const std::function<void(double)>& progress) {
  const std::vector<Event>& ev = nav.ev;
  const size_t n_ev = ev.size();
  for (size_t i = 0; i < n_ev; ++i) {
    const Event& e = ev[i];
    if (progress && i % 65536 == 0) progress(0.7 + 0.25 * double(i) / double(n_ev));
    const Extrinsic& x = src.extr[e.source];
    Stats& st = src.stats[e.source];
    static const Aux kNoAux;
    const Aux& ax = e.aux >= 0 ? nav.aux[e.aux] : kNoAux;
    if (e.kind == Kind::kSvp || e.kind == Kind::kSvs) {
      UpdateSoundSpeed(e, ax);
      continue;
    }
    if (e.kind == Kind::kImu) {
      Predict(e);
      continue;
    }
    // Position fixes may start the filter; everything else waits for it.
    if (!started) {
      Start(e, ax, x, st);
      continue;
    }
    Update(e, ax, x, st);
  }
}

void ForwardPass::Finish() {
  rep.t1 = t_cur;
  if (f.propagated) NewNode();
  rep.accel_bias_mps2 = f.x.ba;
  rep.gyro_bias_radps = f.x.bg;
}

void ForwardPass::Predict(const Event& e) {
  const Mat3& R_body_imu = al.R_body_imu;
  const Vec3 w = R_body_imu * e.a, fb = R_body_imu * e.b;
  if (started) {
    const double dt = e.t - t_cur;
    if (imu_dt_nominal > 0 && dt > 5 * imu_dt_nominal) ++rep.imu_gaps;
    if (dt > 0) {
      f.Propagate(dt, w, fb);
      t_cur = e.t;
    }
    if (t_cur - t_node >= o.node_interval_s - 1e-9) NewNode();
    // Zero-velocity updates while the vehicle holds still for the alignment.
    if (e.t <= al.t_align_end && e.t >= zupt_next_t) UpdateZeroVelocity(e);
    // Magnetometer heading (when no GNSS heading), decimated.
    if (e.flag && !(gnss_heading && e.t - last_gnss_heading_t < 5.0) && e.t >= mag_next_t)
      UpdateMagHeading(e);
  }
  if (imu_dt_nominal == 0 && e.t > al.t_imu0) imu_dt_nominal = e.t - al.t_imu0;
  w_last = w;
  f_last = fb;
  ++rep.imu_samples;
}

void ForwardPass::AdvanceTo(double t) {
  if (t > t_cur) {
    f.Propagate(t - t_cur, w_last, f_last);
    t_cur = t;
  }
}

void ForwardPass::NewNode() {
  if (!nodes.empty() && !f.propagated) return;  // same state as the last node
  nodes.push_back({t_cur, f.x, f.P});
  if (o.smooth) predictions.push_back({f.x, f.P, f.phi});
  f.phi.setIdentity();
  f.propagated = false;
  t_node = t_cur;
}

void ForwardPass::AfterUpdate() {
  nodes.back().x = f.x;
  nodes.back().P = f.P;
}

void ForwardPass::Start(const Event& e, const Aux& ax, const Extrinsic& x, Stats& st) {
  const bool is_fix = (e.kind == Kind::kUsbl && ax.kind2 >= 0) ||
                      (e.kind == Kind::kGnss && ax.kind2 != proto::Gnss::NO_FIX);
  if (!is_fix || e.t < al.t_imu0) {
    ++st.rep.unusable;
    return;
  }
  if (e.kind == Kind::kGnss) {
    StartAt(e.a, ax.cov, x.t, e.t);
  } else {
    // Raw USBL without compensation for the start; later fixes are compensated.
    const Vec3 p = e.flag ? Vec3(e.b + ax.q * e.a) : e.b;
    const Mat3 c =
        e.flag ? Mat3(ax.q.toRotationMatrix() * ax.cov * ax.q.toRotationMatrix().transpose())
               : ax.cov;
    if (ax.kind2 == proto::Usbl::INVERTED_USBL) {
      ++st.rep.unusable;
      return;
    }
    StartAt(p, c, x.t, e.t);
  }
  st.Add(e.t, Eigen::VectorXd::Zero(3), 0.0);
}

void ForwardPass::StartAt(const Vec3& p_fix_ned, const Mat3& cov, const Vec3& lever_body,
                          double t) {
  f.x.p = p_fix_ned - f.x.q.toRotationMatrix() * lever_body;
  f.P.setZero();
  f.P.block<3, 3>(kP, kP) = cov + Mat3::Identity() * 0.01;
  const double sv = t <= al.t_align_end ? 0.1 : 1.0;
  f.P.block<3, 3>(kV, kV) = Mat3::Identity() * sv * sv;
  f.P(kTh + 0, kTh + 0) = f.P(kTh + 1, kTh + 1) = std::pow(0.01, 2);
  f.P(kTh + 2, kTh + 2) = al.heading_sigma * al.heading_sigma;
  f.P.block<3, 3>(kBa, kBa) = Mat3::Identity() * std::pow(o.accel_bias_sigma0_mps2, 2);
  f.P.block<3, 3>(kBg, kBg) = Mat3::Identity() * std::pow(o.gyro_bias_sigma0_radps, 2);
  t_cur = t;
  started = true;
  rep.t0 = t;
  f.phi.setIdentity();
  f.propagated = true;
  NewNode();
}

}  // namespace strata::ingest::localizer_detail
