#include "strata/sim/trajectory.h"

#include <cmath>
#include <stdexcept>

#include "strata/mapping/frames.h"

namespace strata::sim {
namespace {

double Cross(const Eigen::Vector2d& a, const Eigen::Vector2d& b) {
  return a.x() * b.y() - a.y() * b.x();
}

}  // namespace

Trajectory::Trajectory(std::vector<Eigen::Vector2d> w, MotionOptions motion, double t0_s)
    : m_(motion), t0_(t0_s) {
  if (std::string why; !m_.IsValid(&why)) throw std::invalid_argument("motion params: " + why);
  if (w.size() < 2) throw std::invalid_argument("trajectory needs at least two waypoints");
  for (size_t i = 1; i < w.size(); ++i) {
    if ((w[i] - w[i - 1]).norm() < 1e-6) {
      throw std::invalid_argument("trajectory waypoints " + std::to_string(i - 1) + " and " +
                                  std::to_string(i) + " coincide");
    }
  }
  // Fillet every corner with an arc of the turn radius, shrunk so that the tangent
  // points stay within half of each adjacent segment.
  Eigen::Vector2d cursor = w[0];
  double s = 0;
  auto add_line = [&](const Eigen::Vector2d& to) {
    const double len = (to - cursor).norm();
    if (len < 1e-9) return;
    Segment seg;
    seg.start = cursor;
    seg.dir = (to - cursor) / len;
    seg.s0 = s;
    seg.length = len;
    segments_.push_back(seg);
    s += len;
    cursor = to;
  };
  for (size_t i = 1; i + 1 < w.size(); ++i) {
    const Eigen::Vector2d u1 = (w[i] - w[i - 1]).normalized(), u2 = (w[i + 1] - w[i]).normalized();
    const double phi = std::atan2(Cross(u1, u2), u1.dot(u2));  // signed turn, + = left
    if (std::fabs(phi) < 1e-9) continue;
    if (std::fabs(phi) > M_PI - 1e-3)
      throw std::invalid_argument("trajectory reverses at a waypoint");
    const double half = std::tan(std::fabs(phi) / 2);
    const double d_max = 0.5 * std::min((w[i] - w[i - 1]).norm(), (w[i + 1] - w[i]).norm());
    const double d = std::min(m_.turn_radius_m * half, d_max);
    const double radius = d / half;
    const Eigen::Vector2d a = w[i] - d * u1;
    add_line(a);
    Segment arc;
    arc.arc = true;
    arc.sign = phi > 0 ? 1.0 : -1.0;
    const Eigen::Vector2d normal = arc.sign * Eigen::Vector2d(-u1.y(), u1.x());
    arc.center = a + radius * normal;
    arc.radius = radius;
    arc.angle0 = std::atan2(a.y() - arc.center.y(), a.x() - arc.center.x());
    arc.s0 = s;
    arc.length = radius * std::fabs(phi);
    segments_.push_back(arc);
    s += arc.length;
    cursor = w[i] + d * u2;
  }
  add_line(w.back());
  length_ = s;
  const double v = m_.speed_mps, ramp_len = 0.5 * v * m_.ramp_s;
  duration_ = m_.still_s + m_.ramp_s + std::max(0.0, length_ - ramp_len) / v;
}

double Trajectory::ArcLengthAtTau(double tau_since_start) const {
  const double tau = tau_since_start - m_.still_s;
  const double v = m_.speed_mps, T = m_.ramp_s;
  double s;
  if (tau <= 0) {
    s = 0;
  } else if (tau < T) {
    const double u = tau / T;  // speed follows smoothstep 3u^2 - 2u^3; its integral
    s = v * T * (u * u * u - 0.5 * u * u * u * u);
  } else {
    s = 0.5 * v * T + v * (tau - T);
  }
  return std::min(s, length_);
}

double Trajectory::TimeAtArcLength(double s_m) const {
  const double v = m_.speed_mps, T = m_.ramp_s;
  if (s_m >= 0.5 * v * T) return t0_ + m_.still_s + T + (s_m - 0.5 * v * T) / v;
  double lo = t0_ + m_.still_s, hi = lo + T;
  for (int i = 0; i < 60; ++i) {
    const double mid = 0.5 * (lo + hi);
    (ArcLengthAtTau(mid - t0_) < s_m ? lo : hi) = mid;
  }
  return 0.5 * (lo + hi);
}

void Trajectory::PathAt(double s, Eigen::Vector2d& xy, double& heading_rad) const {
  size_t k = 0;
  while (k + 1 < segments_.size() && s > segments_[k].s0 + segments_[k].length) ++k;
  const Segment& seg = segments_[k];
  const double ds = std::clamp(s - seg.s0, 0.0, seg.length);
  Eigen::Vector2d dir;
  if (!seg.arc) {
    xy = seg.start + ds * seg.dir;
    dir = seg.dir;
  } else {
    const double a = seg.angle0 + seg.sign * ds / seg.radius;
    xy = seg.center + seg.radius * Eigen::Vector2d(std::cos(a), std::sin(a));
    dir = seg.sign * Eigen::Vector2d(-std::sin(a), std::cos(a));
  }
  heading_rad = std::atan2(dir.x(), dir.y());  // compass: from north, clockwise
}

void Trajectory::Pose(double t, Eigen::Vector3d& p_map, Eigen::Quaterniond& q_map_body) const {
  PoseAtTau(t - t0_, p_map, q_map_body);
}

void Trajectory::PoseAtTau(double tau, Eigen::Vector3d& p_map,
                           Eigen::Quaterniond& q_map_body) const {
  Eigen::Vector2d xy;
  double heading = 0;
  PathAt(ArcLengthAtTau(tau), xy, heading);
  auto wave = [&](double amp, double period, double phase) {
    return amp * std::sin(2 * M_PI * tau / period + phase);
  };
  const double roll = wave(m_.roll_amp_rad, m_.roll_period_s, 0.3);
  const double pitch = wave(m_.pitch_amp_rad, m_.pitch_period_s, 1.1);
  const double yaw = heading + wave(m_.yaw_amp_rad, m_.yaw_period_s, 2.0);
  const double heave = wave(m_.heave_amp_m, m_.heave_period_s, 0.7);
  p_map = Eigen::Vector3d(xy.x(), xy.y(), m_.surface_z_m - m_.depth_m + heave);
  q_map_body = mapping::NedToEnu(mapping::QuatFromRollPitchYaw(roll, pitch, yaw));
}

Kinematics Trajectory::At(double t) const {
  constexpr double h = 1e-3;
  Kinematics k;
  Eigen::Vector3d p_minus, p_plus;
  Eigen::Quaterniond q_minus, q_plus;
  const double tau = t - t0_;
  PoseAtTau(tau, k.p_map, k.q_map_body);
  PoseAtTau(tau - h, p_minus, q_minus);
  PoseAtTau(tau + h, p_plus, q_plus);
  k.v_map = (p_plus - p_minus) / (2 * h);
  k.a_map = (p_plus - 2 * k.p_map + p_minus) / (h * h);
  // Body rate: q(t+h) = q(t-h) * exp(omega_body * 2h).
  const Eigen::AngleAxisd delta(q_minus.conjugate() * q_plus);
  k.omega_body = delta.axis() * delta.angle() / (2 * h);
  return k;
}

std::vector<Eigen::Vector2d> LawnmowerWaypoints(double x0, double x1, double y0, double y1,
                                                double spacing_m, int cross_lines,
                                                double turn_out_m) {
  std::vector<Eigen::Vector2d> w;
  const int lines = std::max(1, static_cast<int>(std::floor((y1 - y0) / spacing_m + 1e-9)) + 1);
  const double xa = x0 - turn_out_m, xb = x1 + turn_out_m;
  for (int k = 0; k < lines; ++k) {
    const double y = y0 + k * spacing_m;
    if (k % 2 == 0) {
      w.emplace_back(xa, y);
      w.emplace_back(xb, y);
    } else {
      w.emplace_back(xb, y);
      w.emplace_back(xa, y);
    }
  }
  const double y_last = y0 + (lines - 1) * spacing_m;
  // Leave the last line north, then run the cross lines south and north alternately.
  if (cross_lines > 0) w.emplace_back(w.back().x(), y_last + turn_out_m);
  for (int c = 0; c < cross_lines; ++c) {
    const double x = x0 + (c + 1) * (x1 - x0) / (cross_lines + 1);
    const bool south = c % 2 == 0;
    w.emplace_back(x, south ? y_last + turn_out_m : y0 - turn_out_m);
    w.emplace_back(x, south ? y0 - turn_out_m : y_last + turn_out_m);
  }
  return w;
}

}  // namespace strata::sim
