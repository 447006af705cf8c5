// The localizer forward filter's updates, one per aid: each builds its residual, Jacobian
// and noise and passes them through the source's gate (localizer_steps.h).
#include <Eigen/Geometry>
#include <algorithm>
#include <cmath>

#include "strata/log.pb.h"
#include "strata/mapping/frames.h"

#include "eskf.h"
#include "localizer_steps.h"

namespace strata::ingest::localizer_detail {

using namespace eskf;  // NOLINT(google-build-using-namespace): the filter core, internal

template <class Res, class Jac, class Cov>
void ForwardPass::Apply(Res r, Jac H, Cov R, int source, double t) {
  NewNode();
  constexpr int M = decltype(r)::RowsAtCompileTime;
  Stats& st = src.stats[source];
  double thr = gate[source][M];
  // Re-acquire after a long refusal (the filter, not the sensor, may be wrong), with a
  // wide but finite gate: a non-finite or absurd innovation never gets in.
  if (st.consecutive_rejects >= 10) thr = 100 * thr;
  const double nis = f.Update<M>(r, H, R, thr);
  st.Add(t, r, nis);
  if (nis >= 0) AfterUpdate();
}

void ForwardPass::UpdateSoundSpeed(const Event& e, const Aux& ax) {
  if (e.kind == Kind::kSvp) {
    profile = ax.kind2;
    return;
  }
  if (e.s1 > 1000 && e.s1 < 2000) c_svs = e.s1;
}

void ForwardPass::Update(const Event& e, const Aux& ax, const Extrinsic& x, Stats& st) {
  AdvanceTo(e.t);
  const Mat3 Rnb = f.x.q.toRotationMatrix();
  switch (e.kind) {
    case Kind::kUsbl:
      UpdateUsbl(e, ax, x, st, Rnb);
      break;
    case Kind::kGnss:
      UpdateGnss(e, ax, x, st, Rnb);
      break;
    case Kind::kDvl:
      UpdateDvl(e, ax, x, st, Rnb);
      break;
    case Kind::kPressure:
      UpdatePressure(e, x, st, Rnb);
      break;
    default:
      break;
  }
}

void ForwardPass::UpdateZeroVelocity(const Event& e) {
  zupt_next_t = e.t + 0.1;
  Eigen::Matrix<double, 3, 15> H = Eigen::Matrix<double, 3, 15>::Zero();
  H.block<3, 3>(0, kV).setIdentity();
  const Mat3 R = Mat3::Identity() * o.zupt_sigma_mps * o.zupt_sigma_mps;
  NewNode();
  if (f.Update<3>(-f.x.v, H, R, INFINITY) >= 0) AfterUpdate();
}

void ForwardPass::UpdateMagHeading(const Event& e) {
  mag_next_t = e.t + 1.0 / o.mag_rate_hz;
  const Mat3 Rnb = f.x.q.toRotationMatrix();
  const double yaw = Yaw(Rnb);
  const Mat3 level = Eigen::AngleAxisd(-yaw, Vec3::UnitZ()).toRotationMatrix() * Rnb;
  const Vec3 ml = level * (al.R_body_imu * e.c - rep.hard_iron_ut);
  const double z = rep.declination_rad - std::atan2(ml.y(), ml.x());
  Eigen::Matrix<double, 1, 1> res(WrapPi(z - yaw));
  Eigen::Matrix<double, 1, 15> H = Eigen::Matrix<double, 1, 15>::Zero();
  H.block<1, 3>(0, kTh) = YawJacobianLocal(Rnb);
  Eigen::Matrix<double, 1, 1> R(o.mag_sigma_rad * o.mag_sigma_rad);
  const int ms = src.mag[e.source];
  ++src.stats[ms].rep.records;
  Apply(res, H, R, ms, e.t);
}

double ForwardPass::UsblRangeScale(const Event& e) const {
  // Sound speed compensation: scale the range by the profile's mean speed over
  // the path against the speed the system used.
  double scale = 1;
  if (profile >= 0 && e.s1 > 0) {
    const double d_ref = e.b.z() + water_level_m;
    const double d_tgt = f.x.p.z() + water_level_m;
    // Travel time is the integral of ds / c: the path's speed is the harmonic mean.
    double slowness = 0;
    for (int k = 0; k < 16; ++k)
      slowness += 1 / nav.profiles[profile].SpeedAt(d_ref + (k + 0.5) / 16 * (d_tgt - d_ref));
    scale = 16 / slowness / e.s1;
  }
  return scale;
}

void ForwardPass::UpdateUsbl(const Event& e, const Aux& ax, const Extrinsic& x, Stats& st,
                             const Mat3& Rnb) {
  if (ax.kind2 < 0) {
    ++st.rep.unusable;
    return;
  }
  Vec3 z, lever = x.t;
  Mat3 R = ax.cov;
  if (e.flag) {
    const double scale = UsblRangeScale(e);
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
  AddFix(e.t, z - Rnb * lever, R);
  const Vec3 res = z - (f.x.p + Rnb * lever);
  Eigen::Matrix<double, 3, 15> H = Eigen::Matrix<double, 3, 15>::Zero();
  H.block<3, 3>(0, kP).setIdentity();
  H.block<3, 3>(0, kTh) = -Rnb * Skew(lever);
  Apply(res, H, R, e.source, e.t);
}

void ForwardPass::UpdateGnss(const Event& e, const Aux& ax, const Extrinsic& x, Stats& st,
                             const Mat3& Rnb) {
  if (ax.kind2 == proto::Gnss::NO_FIX) {
    ++st.rep.unusable;
    return;
  }
  AddFix(e.t, e.a - Rnb * x.t, ax.cov);
  const Vec3 res = e.a - (f.x.p + Rnb * x.t);
  Eigen::Matrix<double, 3, 15> H = Eigen::Matrix<double, 3, 15>::Zero();
  H.block<3, 3>(0, kP).setIdentity();
  H.block<3, 3>(0, kTh) = -Rnb * Skew(x.t);
  Apply(res, H, Mat3(ax.cov), e.source, e.t);
  if (e.flag) UpdateGnssHeading(e, ax);
}

void ForwardPass::UpdateGnssHeading(const Event& e, const Aux& ax) {
  // Dual-antenna heading: the heading of the body x axis (antenna baseline
  // along x assumed).
  const int hs = src.heading[e.source];
  ++src.stats[hs].rep.records;
  const Mat3 Rn = f.x.q.toRotationMatrix();
  Eigen::Matrix<double, 1, 1> hr(WrapPi(e.s1 - Yaw(Rn)));
  Eigen::Matrix<double, 1, 15> Hh = Eigen::Matrix<double, 1, 15>::Zero();
  Hh.block<1, 3>(0, kTh) = YawJacobianLocal(Rn);
  Eigen::Matrix<double, 1, 1> Rh(std::max(ax.s2, 1e-3) * std::max(ax.s2, 1e-3));
  Apply(hr, Hh, Rh, hs, e.t);
  last_gnss_heading_t = e.t;
}

void ForwardPass::UpdateDvl(const Event& e, const Aux& ax, const Extrinsic& x, Stats& st,
                            const Mat3& Rnb) {
  if (!e.flag) {
    ++st.rep.unusable;
    return;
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
  Apply(res, H, Mat3(ax.cov * scale * scale), e.source, e.t);
}

void ForwardPass::UpdatePressure(const Event& e, const Extrinsic& x, Stats& st, const Mat3& Rnb) {
  if (!(e.s1 > 0)) {
    ++st.rep.unusable;
    return;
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
  Apply(res, H, R, e.source, e.t);
}

void ForwardPass::AddFix(double t, const Vec3& p_ned, const Mat3& cov_ned) {
  PoseWithCov p;
  p.t = t;
  p.pose.p_map = mapping::NedToEnu(p_ned);
  p.pose.q_map_body = mapping::NedToEnu(f.x.q);
  p.cov.block<3, 3>(0, 0) = mapping::R_enu_ned() * cov_ned * mapping::R_enu_ned().transpose();
  fixes.push_back(p);
}

}  // namespace strata::ingest::localizer_detail
