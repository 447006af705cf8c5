/// @file eskf.h
/// @brief The error-state Kalman filter core of localizer.cpp (internal): rotation helpers,
/// the nominal state and its (+)/(-) operators, and the 15-state filter with its IMU
/// propagation and gated update. See localizer.h for the design.
#pragma once

#include <Eigen/Core>
#include <Eigen/Geometry>
#include <cmath>

#include "rotation.h"

namespace strata::ingest::eskf {

using Vec3 = Eigen::Vector3d;
using Mat3 = Eigen::Matrix3d;
using Quat = Eigen::Quaterniond;
using Vec15 = Eigen::Matrix<double, 15, 1>;
using Mat15 = Eigen::Matrix<double, 15, 15>;
// Error-state layout.
constexpr int kP = 0, kV = 3, kTh = 6, kBa = 9, kBg = 12;

using rotation::ExpQ;
using rotation::LogQ;
using rotation::Skew;

inline double WrapPi(double a) { return std::remainder(a, 2 * M_PI); }

/// Nominal state: NED position and velocity, attitude body (FRD) -> NED, biases.
struct Nominal {
  Vec3 p = Vec3::Zero(), v = Vec3::Zero();
  Quat q = Quat::Identity();
  Vec3 ba = Vec3::Zero(), bg = Vec3::Zero();
};

inline Nominal Plus(const Nominal& x, const Vec15& d) {
  Nominal y = x;
  y.p += d.segment<3>(kP);
  y.v += d.segment<3>(kV);
  y.q = (x.q * ExpQ(d.segment<3>(kTh))).normalized();
  y.ba += d.segment<3>(kBa);
  y.bg += d.segment<3>(kBg);
  return y;
}

/// a (-) b in the error-state coordinates of b.
inline Vec15 Minus(const Nominal& a, const Nominal& b) {
  Vec15 d;
  d.segment<3>(kP) = a.p - b.p;
  d.segment<3>(kV) = a.v - b.v;
  d.segment<3>(kTh) = LogQ(b.q.conjugate() * a.q);
  d.segment<3>(kBa) = a.ba - b.ba;
  d.segment<3>(kBg) = a.bg - b.bg;
  return d;
}

/// Heading (yaw) of a body -> NED rotation and its derivative with respect to a local
/// (body-frame) rotation error.
inline double Yaw(const Mat3& r) { return std::atan2(r(1, 0), r(0, 0)); }
inline Eigen::RowVector3d YawJacobianLocal(const Mat3& r) {
  const double h = r(0, 0) * r(0, 0) + r(1, 0) * r(1, 0);
  const Eigen::RowVector3d d_global(-r(2, 0) * r(0, 0) / h, -r(2, 0) * r(1, 0) / h, 1.0);
  return d_global * r;  // global perturbation = R * local
}

// ---------------------------------------------------------------- filter

class Eskf {
 public:
  Nominal x;
  Mat15 P = Mat15::Identity();
  Mat15 phi = Mat15::Identity();  // accumulated since the last node
  bool propagated = false;
  Vec3 g_ned{0, 0, 9.8};
  double q_acc = 0, q_gyro = 0, q_ba = 0, q_bg = 0;  // spectral densities

  /// One IMU step of dt with mean rate w_m and mean specific force f_m.
  void Propagate(double dt, const Vec3& w_m, const Vec3& f_m) {
    if (dt <= 0) return;
    const Vec3 w = w_m - x.bg, f = f_m - x.ba;
    const Mat3 r_mid = (x.q * ExpQ(0.5 * dt * w)).toRotationMatrix();
    const Vec3 a = r_mid * f + g_ned;
    x.p += x.v * dt + 0.5 * a * dt * dt;
    x.v += a * dt;
    x.q = (x.q * ExpQ(w * dt)).normalized();
    // Phi = I + F dt, F's non-zero blocks: dp/dv = I; dv/dth = -R [f]x; dv/dba = -R;
    // dth/dth = -[w]x; dth/dbg = -I.
    const Mat3 A = -r_mid * Skew(f) * dt, B = -r_mid * dt, W = -Skew(w) * dt;
    auto left = [&](const Mat15& m) {
      Mat15 o = m;
      o.middleRows<3>(kP) += dt * m.middleRows<3>(kV);
      o.middleRows<3>(kV) += A * m.middleRows<3>(kTh) + B * m.middleRows<3>(kBa);
      o.middleRows<3>(kTh) += W * m.middleRows<3>(kTh) - dt * m.middleRows<3>(kBg);
      return o;
    };
    const Mat15 m = left(P);
    P = left(m.transpose());
    for (int i = 0; i < 3; ++i) {
      P(kV + i, kV + i) += q_acc * dt;
      P(kTh + i, kTh + i) += q_gyro * dt;
      P(kBa + i, kBa + i) += q_ba * dt;
      P(kBg + i, kBg + i) += q_bg * dt;
    }
    phi = left(phi);
    propagated = true;
  }

  /// Gated update with residual r = z - h(x). Returns the NIS, or a negative value
  /// (minus the NIS) if the gate refused it.
  template <int M>
  double Update(const Eigen::Matrix<double, M, 1>& r, const Eigen::Matrix<double, M, 15>& H,
                const Eigen::Matrix<double, M, M>& R, double gate) {
    const Eigen::Matrix<double, 15, M> PHt = P * H.transpose();
    const Eigen::Matrix<double, M, M> S = H * PHt + R;
    const Eigen::Matrix<double, M, M> S_inv = S.inverse();  // closed form for M <= 3
    const double nis = r.dot(S_inv * r);
    if (!std::isfinite(nis) || !(nis <= gate)) return -std::max(std::fabs(nis), 1e-300);
    const Eigen::Matrix<double, 15, M> K = PHt * S_inv;
    const Vec15 dx = K * r;
    const Mat15 IKH = Mat15::Identity() - K * H;
    P = IKH * P * IKH.transpose() + K * R * K.transpose();  // Joseph form
    P = 0.5 * (P + P.transpose()).eval();
    x = Plus(x, dx);
    return nis;
  }
};

}  // namespace strata::ingest::eskf
