// Scan-to-map registration on the TSDF (map_registration.h).
#include "strata/ingest/map_registration.h"

#include <Eigen/Cholesky>
#include <Eigen/Geometry>
#include <algorithm>
#include <cmath>

#include "rotation.h"

namespace strata::ingest {

namespace {

using Vec6 = Eigen::Matrix<double, 6, 1>;
using Mat6 = Eigen::Matrix<double, 6, 6>;

/// [x y z rx ry rz] (the localizer's order) to [w v] (the correction's).
Mat6 ToWv(const Mat6& cov_xyz_rot) {
  Eigen::PermutationMatrix<6> perm;
  perm.indices() << 3, 4, 5, 0, 1, 2;  // row i of the result is row perm(i) of the input
  Mat6 out;
  for (int r = 0; r < 6; ++r)
    for (int c = 0; c < 6; ++c) out(r, c) = cov_xyz_rot(perm.indices()(r), perm.indices()(c));
  return out;
}

/// The map's signed distance at x and its gradient, trilinear over the eight voxels
/// around x; false unless all eight are active with weight >= min_weight.
class SurfaceSampler {
 public:
  SurfaceSampler(const mapping::TsdfVolume& map, float min_weight)
      : sdf_(map.sdf()->getConstAccessor()),
        w_(map.weight()->getConstAccessor()),
        vs_(map.config().voxel_m),
        min_code_(map.WeightCodeAtLeast(min_weight)) {}

  bool Sample(const Eigen::Vector3d& x, double& d, Eigen::Vector3d& grad) {
    const Eigen::Vector3d u = x / vs_;
    const Eigen::Vector3d b = u.array().floor();
    const Eigen::Vector3d f = u - b;
    const openvdb::Coord base(static_cast<int>(b.x()), static_cast<int>(b.y()),
                              static_cast<int>(b.z()));
    double v[2][2][2];
    for (int i = 0; i < 2; ++i)
      for (int j = 0; j < 2; ++j)
        for (int k = 0; k < 2; ++k) {
          const openvdb::Coord c = base.offsetBy(i, j, k);
          float value = 0;
          if (!sdf_.probeValue(c, value) || w_.getValue(c) < min_code_) return false;
          v[i][j][k] = value;
        }
    const auto lerp = [](double a, double b2, double t) { return a + (b2 - a) * t; };
    // Along z, then y, then x; the gradient from the differences of the faces.
    double vz[2][2], dz[2][2];
    for (int i = 0; i < 2; ++i)
      for (int j = 0; j < 2; ++j) {
        vz[i][j] = lerp(v[i][j][0], v[i][j][1], f.z());
        dz[i][j] = v[i][j][1] - v[i][j][0];
      }
    const double vy0 = lerp(vz[0][0], vz[0][1], f.y()), vy1 = lerp(vz[1][0], vz[1][1], f.y());
    d = lerp(vy0, vy1, f.x());
    grad.x() = (vy1 - vy0) / vs_;
    grad.y() = lerp(vz[0][1] - vz[0][0], vz[1][1] - vz[1][0], f.x()) / vs_;
    grad.z() = lerp(lerp(dz[0][0], dz[0][1], f.y()), lerp(dz[1][0], dz[1][1], f.y()), f.x()) / vs_;
    return true;
  }

 private:
  openvdb::FloatGrid::ConstAccessor sdf_;
  mapping::WeightGrid::ConstAccessor w_;
  double vs_;
  uint32_t min_code_;
};

}  // namespace

MapRegistrar::MapRegistrar(MapRegistrationOptions options, PoseCovAt cov_at,
                           const Eigen::Matrix<double, 6, 6>& fallback)
    : o_(options), cov_at_(std::move(cov_at)), fallback_(fallback) {}

void MapRegistrar::Restore(const Eigen::Matrix<double, 6, 1>& c,
                           const Eigen::Matrix<double, 6, 6>& P, double t_last) {
  if (!c.allFinite() || !P.allFinite()) return;
  c_ = c;
  P_ = P;
  t_last_ = t_last;
  started_ = true;
}

namespace {

Pose Apply(const Vec6& c, const Pose& pose) {
  Pose out;
  out.p_map = pose.p_map + c.tail<3>();
  out.q_map_body = (rotation::ExpQ(c.head<3>()) * pose.q_map_body).normalized();
  return out;
}

/// Moves a window's scans (soundings and origins) and their poses by the rotation dq about
/// each scan's vehicle position and the translation v.
void MoveWindow(std::vector<PreparedScan>& scans, std::vector<Pose>& poses,
                const Eigen::Quaterniond& dq, const Eigen::Vector3d& v) {
  for (size_t s = 0; s < scans.size(); ++s) {
    const Eigen::Vector3d p = poses[s].p_map;
    for (Eigen::Vector3f& xf : scans[s].points_map) {
      const Eigen::Vector3d x = xf.cast<double>();
      xf = (p + dq * (x - p) + v).cast<float>();
    }
    scans[s].origin_map = p + dq * (scans[s].origin_map - p) + v;
    poses[s].p_map = p + v;
    poses[s].q_map_body = (dq * poses[s].q_map_body).normalized();
  }
}

}  // namespace

Pose MapRegistrar::Corrected(const Pose& pose) const { return Apply(c_, pose); }

std::vector<Vec6> SmoothCorrections(const std::vector<RegistrationWindow>& windows) {
  const size_t n = windows.size();
  std::vector<Vec6> out(n);
  if (n == 0) return out;
  out[n - 1] = windows[n - 1].c_post;
  for (size_t k = n - 1; k-- > 0;) {
    const RegistrationWindow &w = windows[k], &next = windows[k + 1];
    if (next.restarted) {
      out[k] = w.c_post;
      continue;
    }
    // G = P_k|k F^T P_k+1|k^-1 with F = I, P_k+1|k being the walk's prediction (P_link:
    // also where the filter capped its prior at the localization's with no correction
    // to forget, so that the link weakens with the time between the windows).
    Mat6 prior = next.P_link;
    prior.diagonal().array() += 1e-15;
    const Eigen::LDLT<Mat6> ldlt(prior);
    const Mat6 G = ldlt.solve(w.P_post.transpose()).transpose();  // P_post P_link^-1
    const Vec6 c = w.c_post + G * (out[k + 1] - next.c_prior);
    out[k] = ldlt.info() == Eigen::Success && c.allFinite() ? c : w.c_post;
  }
  return out;
}

CorrectionTrack::CorrectionTrack(std::vector<double> t_s, std::vector<Vec6> c) {
  if (t_s.size() != c.size()) return;
  // In time order (a ping logged late can put a window's middle behind the one before).
  std::vector<size_t> order(t_s.size());
  for (size_t i = 0; i < order.size(); ++i) order[i] = i;
  std::stable_sort(order.begin(), order.end(), [&](size_t a, size_t b) { return t_s[a] < t_s[b]; });
  for (size_t i : order) t_.push_back(t_s[i]), c_.push_back(c[i]);
}

Vec6 CorrectionTrack::At(double t) const {
  if (t_.empty()) return Vec6::Zero();
  const auto it = std::upper_bound(t_.begin(), t_.end(), t);
  if (it == t_.begin()) return c_.front();
  if (it == t_.end()) return c_.back();
  const size_t k = static_cast<size_t>(it - t_.begin());
  const double span = t_[k] - t_[k - 1];
  const double u = span > 0 ? (t - t_[k - 1]) / span : 1.0;
  return (1 - u) * c_[k - 1] + u * c_[k];
}

Pose CorrectionTrack::Corrected(const Pose& pose, double t) const { return Apply(At(t), pose); }

namespace {

/// A window aligned to the map's surface: the step `delta` about each scan's vehicle
/// position by Gauss-Newton on the point-to-surface distances (Huber-weighted), with the
/// prior `P_inv` on the step; `A` the last normal matrix, `used` the last iteration's
/// points; `solved` false if a step was not finite.
struct WindowFit {
  Vec6 delta = Vec6::Zero();
  Mat6 A = Mat6::Zero();
  size_t used = 0;
  bool solved = true;
};

WindowFit FitWindow(const mapping::TsdfVolume& map, const std::vector<PreparedScan>& scans,
                    const std::vector<Pose>& poses, const Mat6& P_inv,
                    const MapRegistrationOptions& o) {
  SurfaceSampler sampler(map, o.min_weight);
  const double info = 1 / (o.point_sigma_m * o.point_sigma_m);
  WindowFit fit;
  Vec6& delta = fit.delta;  // the step about each scan's vehicle position
  Mat6& A = fit.A;
  size_t& used = fit.used;
  for (int iter = 0; iter < o.iterations; ++iter) {
    Mat6 H = Mat6::Zero();
    Vec6 g = Vec6::Zero();
    used = 0;
    const Eigen::Vector3d w = delta.head<3>(), v = delta.tail<3>();
    for (size_t s = 0; s < scans.size(); ++s) {
      const Eigen::Vector3d& p = poses[s].p_map;
      for (const Eigen::Vector3f& xf : scans[s].points_map) {
        const Eigen::Vector3d a = xf.cast<double>() - p;
        const Eigen::Vector3d x = xf.cast<double>() + w.cross(a) + v;
        double d;
        Eigen::Vector3d grad;
        if (!sampler.Sample(x, d, grad) || std::abs(d) > o.max_abs_sdf_m) continue;
        const double gn = grad.norm();
        if (!(gn > 0.5 && gn < 1.5)) continue;  // not a clean surface (a corner, an edge)
        Vec6 J;
        J.head<3>() = a.cross(grad);
        J.tail<3>() = grad;
        const double hw = std::abs(d) <= o.huber_m ? 1.0 : o.huber_m / std::abs(d);
        H.noalias() += (info * hw) * J * J.transpose();
        g.noalias() += (info * hw * d) * J;
        ++used;
      }
    }
    if (used < o.min_points) break;
    // Gauss-Newton with the prior on the step: (H + P^-1) dx = -(g + P^-1 delta).
    A = H + P_inv;
    const Vec6 dx = A.ldlt().solve(-(g + P_inv * delta));
    if (!dx.allFinite()) {
      fit.solved = false;
      return fit;
    }
    delta += dx;
    if (dx.tail<3>().norm() < 1e-4 && dx.head<3>().norm() < 1e-5) break;
  }
  return fit;
}

}  // namespace

void MapRegistrar::Register(const mapping::TsdfVolume& map, std::vector<PreparedScan>& scans,
                            std::vector<Pose>& poses) {
  if (scans.empty()) return;
  ++stats_.windows;
  const double t = scans.front().t_s;
  // The prior: the running correction's covariance grown since the last window, at most
  // the localization's own.
  Mat6 loc = ToWv(cov_at_(t));
  if (!loc.allFinite() || !(loc.diagonal().array() > 0).all()) {
    // A localization covariance that is not one (NaN, a zero or negative variance): the
    // registration must not be switched off by it, nor made overconfident.
    ++stats_.bad_covariance;
    loc = ToWv(fallback_);
  }
  bool restarted = false;
  Mat6 P_link;  // the prior by the walk alone, before any restart
  if (!started_) {
    P_ = P_link = loc;
    started_ = true;
    restarted = true;
  } else {
    const double dt = std::max(0.0, t - t_last_);
    P_.diagonal().head<3>().array() += o_.q_rot_rad * o_.q_rot_rad * dt;
    P_.diagonal().tail<3>().array() += o_.q_pos_m * o_.q_pos_m * dt;
    P_link = P_;
    // Knowing less than the localization itself (it improved: a fix came back, or the
    // windows have not aligned for long): the localization is the better estimate, and
    // the correction starts again from it. Keeping the old mean with the tighter
    // covariance would gate out the windows that should undo it.
    if (P_.trace() > loc.trace()) {
      if (!c_.isZero()) {
        // A correction is forgotten: the smoother's chain is cut here. The window's scans
        // were prepared at the old correction (Corrected()); they go back to the
        // localization's poses, which the step below is then measured from.
        restarted = true;
        ++stats_.restarts;
        MoveWindow(scans, poses, rotation::ExpQ(-c_.head<3>()), -c_.tail<3>());
      }
      P_ = loc;
      c_.setZero();
    }
  }
  t_last_ = t;
  {
    RegistrationWindow rw;
    rw.t_s = 0.5 * (scans.front().t_s + scans.back().t_s);
    rw.c_prior = rw.c_post = c_;
    rw.P_post = P_;
    rw.P_link = P_link;
    rw.restarted = restarted;
    windows_.push_back(rw);
  }
  Mat6 P = P_;
  P.diagonal().array() += 1e-12;  // a zero covariance block must not make it singular
  const Eigen::LDLT<Mat6> P_ldlt(P);
  const Mat6 P_inv = P_ldlt.solve(Mat6::Identity());
  if (P_ldlt.info() != Eigen::Success || !P_inv.allFinite()) {
    ++stats_.refused_solve;
    return;
  }

  const WindowFit fit = FitWindow(map, scans, poses, P_inv, o_);
  if (!fit.solved) {
    ++stats_.refused_solve;
    return;
  }
  const Vec6& delta = fit.delta;
  const Mat6& A = fit.A;
  const size_t used = fit.used;
  if (used < o_.min_points) {
    ++stats_.refused_few_points;
    return;
  }
  if (delta.dot(P_inv * delta) > o_.gate_chi2) {
    ++stats_.refused_gate;
    return;
  }
  // The filter's update: the posterior of the step is that of the correction.
  const Mat6 posterior = A.ldlt().solve(Mat6::Identity());
  if (!posterior.allFinite()) {
    ++stats_.refused_solve;
    return;
  }
  ++stats_.accepted;
  c_ += delta;
  P_ = 0.5 * (posterior + posterior.transpose());
  windows_.back().c_post = c_;
  windows_.back().P_post = P_;
  stats_.max_correction_pos_m = std::max(stats_.max_correction_pos_m, c_.tail<3>().norm());
  MoveWindow(scans, poses, rotation::ExpQ(delta.head<3>()), delta.tail<3>());
}

}  // namespace strata::ingest
