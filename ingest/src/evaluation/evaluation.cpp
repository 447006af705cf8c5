#include "strata/ingest/evaluation.h"
#include "text_util.h"

#include <Eigen/SVD>
#include <algorithm>
#include <cmath>
#include <cstdio>
#include <fstream>
#include <functional>
#include <numeric>
#include <sstream>
#include <string>

namespace strata::ingest {
namespace {

using detail::Invalid;
using detail::Num;

// Index of the element of sorted `t` nearest to `x`, the earlier on a tie: numpy's
// argmin(|t - x|) in evo's sync.matching_time_indices, by bisection.
size_t Nearest(const std::vector<double>& t, double x) {
  const size_t k = std::lower_bound(t.begin(), t.end(), x) - t.begin();
  if (k == 0) return 0;
  if (k == t.size()) return k - 1;
  return std::fabs(t[k] - x) < std::fabs(t[k - 1] - x) ? k : k - 1;
}

bool Increasing(const std::vector<double>& t) {
  return std::adjacent_find(t.begin(), t.end(), std::greater_equal<double>()) == t.end();
}

// The error of E in the unit of `relation` (evo metrics.APE / RPE process_data).
double PoseError(const Eigen::Isometry3d& E, PoseRelation relation) {
  switch (relation) {
    case PoseRelation::kTranslation:
      return E.translation().norm();
    case PoseRelation::kRotation:
      return (E.linear() - Eigen::Matrix3d::Identity()).norm();
    case PoseRelation::kRotationAngleDeg:
      return RotationAngleRad(E.linear()) * 180.0 / M_PI;
    case PoseRelation::kRotationAngleRad:
      return RotationAngleRad(E.linear());
    case PoseRelation::kFull:
      return (E.matrix() - Eigen::Matrix4d::Identity()).norm();
  }
  return 0;
}

// evo filters.filter_pairs_by_index.
std::vector<std::pair<size_t, size_t>> PairsByIndex(size_t n, size_t delta, bool all_pairs) {
  std::vector<std::pair<size_t, size_t>> pairs;
  if (all_pairs) {
    for (size_t i = 0; i + delta < n; ++i) pairs.emplace_back(i, i + delta);
  } else {
    for (size_t i = 0; i + delta < n; i += delta) pairs.emplace_back(i, i + delta);
  }
  return pairs;
}

// evo filters.filter_pairs_by_path: consecutive pairs each `delta_m` of path long, or
// (all_pairs) for every start the end whose path length is nearest `delta_m`, within tol_m.
std::vector<std::pair<size_t, size_t>> PairsByPath(const std::vector<Eigen::Isometry3d>& poses,
                                                   double delta_m, double tol_m, bool all_pairs) {
  std::vector<std::pair<size_t, size_t>> pairs;
  const size_t n = poses.size();
  if (all_pairs) {
    std::vector<double> d(n, 0.0);  // geometry.accumulated_distances
    for (size_t k = 1; k < n; ++k)
      d[k] = d[k - 1] + (poses[k - 1].translation() - poses[k].translation()).norm();
    for (size_t i = 0; i + 1 < n; ++i) {
      const auto v = [&](auto it) { return std::fabs((*it - d[i]) - delta_m); };
      // argmin over k > i of |d_k - d_i - delta|, the first on a tie; d is non-decreasing.
      const auto first = d.begin() + static_cast<long>(i) + 1;
      const auto hi = std::partition_point(first, d.end(),
                                           [&](double dk) { return (dk - d[i]) - delta_m < 0; });
      auto best = hi;
      if (hi != first) {
        const auto lo = std::lower_bound(first, hi, *(hi - 1));
        if (hi == d.end() || v(lo) <= v(hi)) best = lo;
      }
      if (v(best) > tol_m) continue;
      pairs.emplace_back(i, static_cast<size_t>(best - d.begin()));
    }
  } else {
    std::vector<size_t> ids;
    double path_m = 0;
    for (size_t i = 0; i < n; ++i) {
      if (i > 0) path_m += (poses[i].translation() - poses[i - 1].translation()).norm();
      if (path_m >= delta_m) {
        ids.push_back(i);
        path_m = 0;
      }
    }
    for (size_t k = 1; k < ids.size(); ++k) pairs.emplace_back(ids[k - 1], ids[k]);
  }
  return pairs;
}

}  // namespace

EvalTrajectory ToEvalTrajectory(const PoseTrajectory& trajectory) {
  EvalTrajectory out;
  out.t_s = trajectory.times();
  out.T_map_body.reserve(trajectory.size());
  for (const auto& p : trajectory.poses()) {
    Eigen::Isometry3d T = Eigen::Isometry3d::Identity();
    T.linear() = p.q_map_body.toRotationMatrix();
    T.translation() = p.p_map;
    out.T_map_body.push_back(T);
  }
  return out;
}

Result<EvalTrajectory> ReadKitti(const std::string& path) {
  std::ifstream in(path);
  if (!in) return MakeError(ErrorCode::kIo, "cannot open trajectory '" + path + "'");
  EvalTrajectory out;
  std::string line;
  for (size_t n = 1; std::getline(in, line); ++n) {
    const auto first = line.find_first_not_of(" \t\r");
    if (first == std::string::npos || line[first] == '#') continue;
    std::istringstream ls(line);
    double v[12];
    for (double& x : v) ls >> x;
    std::string rest;
    if (!ls || (ls >> rest) || !std::all_of(v, v + 12, [](double x) { return std::isfinite(x); }))
      return Invalid(path + ":" + std::to_string(n) + ": expected 12 finite numbers (3x4 [R|t])");
    Eigen::Isometry3d T = Eigen::Isometry3d::Identity();
    for (int r = 0; r < 3; ++r)
      for (int c = 0; c < 4; ++c) T.matrix()(r, c) = v[4 * r + c];
    out.T_map_body.push_back(T);
  }
  if (out.T_map_body.empty()) return Invalid(path + ": no poses");
  return out;
}

Result<EvalTrajectory> ReadEvalTrajectory(const std::string& path, TrajectoryFormat format) {
  if (format == TrajectoryFormat::kKitti) return ReadKitti(path);
  auto tum = PoseTrajectory::ReadTum(path);
  if (!tum.ok()) return tum.error();
  return ToEvalTrajectory(*tum);
}

Result<MatchedPoses> Associate(const EvalTrajectory& ref, const EvalTrajectory& est,
                               double max_diff_s) {
  if (ref.has_times() != est.has_times())
    return Invalid("cannot associate a trajectory with times and one without");
  MatchedPoses m;
  if (!ref.has_times()) {
    // KITTI: by index, like evo (which requires the same number of poses).
    if (ref.T_map_body.size() != est.T_map_body.size()) {
      return Invalid("trajectories without times must have the same number of poses (" +
                     std::to_string(ref.T_map_body.size()) + " vs " +
                     std::to_string(est.T_map_body.size()) + ")");
    }
    m.T_ref = ref.T_map_body;
    m.T_est = est.T_map_body;
    return m;
  }
  if (!Increasing(ref.t_s) || !Increasing(est.t_s))
    return Invalid("trajectory times must be strictly increasing");
  // sync.associate_trajectories: match the shorter trajectory (est on a tie) to the longer.
  const bool est_short = est.t_s.size() <= ref.t_s.size();
  const EvalTrajectory& shorter = est_short ? est : ref;
  const EvalTrajectory& longer = est_short ? ref : est;
  for (size_t i = 0; i < shorter.t_s.size(); ++i) {
    const size_t j = Nearest(longer.t_s, shorter.t_s[i]);
    if (!(std::fabs(longer.t_s[j] - shorter.t_s[i]) <= max_diff_s)) continue;
    const size_t r = est_short ? j : i, e = est_short ? i : j;
    m.t_s.push_back(ref.t_s[r]);
    m.T_ref.push_back(ref.T_map_body[r]);
    m.T_est.push_back(est.T_map_body[e]);
  }
  if (m.size() == 0) {
    return Invalid("no matching times between the trajectories within " + Num(max_diff_s) + " s");
  }
  return m;
}

Result<Sim3> Umeyama(const Eigen::Matrix3Xd& src, const Eigen::Matrix3Xd& dst, bool with_scale) {
  if (src.cols() != dst.cols()) return Invalid("Umeyama: point sets differ in size");
  if (src.cols() < 3) return Invalid("Umeyama: needs at least 3 points");
  // Degenerate covariance (evo geometry.umeyama_alignment): rank < 2, e.g. collinear points.
  const Eigen::Matrix3Xd src_c = src.colwise() - src.rowwise().mean();
  const Eigen::Matrix3Xd dst_c = dst.colwise() - dst.rowwise().mean();
  const Eigen::Vector3d sv =
      Eigen::JacobiSVD<Eigen::Matrix3d>(dst_c * src_c.transpose()).singularValues();
  if (!(sv(1) > 1e-12 * sv(0)))
    return Invalid("degenerate covariance rank, Umeyama alignment is not possible");
  const Eigen::Matrix4d T = Eigen::umeyama(src, dst, with_scale);
  Sim3 s;
  const Eigen::Matrix3d sR = T.topLeftCorner<3, 3>();
  s.scale = with_scale ? std::cbrt(sR.determinant()) : 1.0;
  s.R = sR / s.scale;
  s.t = T.topRightCorner<3, 1>();
  return s;
}

bool PoseErrorOptions::IsValid(std::string* why) const {
  const auto fail = [&](const char* m) {
    if (why) *why = m;
    return false;
  };
  if (!(max_diff_s >= 0)) return fail("max_diff_s must be >= 0");
  if (n_to_align == 0 || n_to_align < -1) return fail("n_to_align must be positive or -1 (all)");
  if (!(delta > 0)) return fail("delta must be positive");
  if (delta_unit == DeltaUnit::kFrames && delta != std::floor(delta))
    return fail("delta must be an integer for frames");
  if (!(rel_delta_tol >= 0)) return fail("rel_delta_tol must be >= 0");
  return true;
}

ErrorStats ComputeStats(std::vector<double> e) {
  ErrorStats s;
  s.n = e.size();
  if (e.empty()) return s;
  const double n = static_cast<double>(e.size());
  s.mean = std::accumulate(e.begin(), e.end(), 0.0) / n;
  s.sse = std::inner_product(e.begin(), e.end(), e.begin(), 0.0);
  s.rmse = std::sqrt(s.sse / n);
  double var = 0;
  for (double x : e) var += (x - s.mean) * (x - s.mean);
  s.std = std::sqrt(var / n);  // population std (numpy's np.std, ddof 0)
  std::sort(e.begin(), e.end());
  s.min = e.front();
  s.max = e.back();
  // numpy median: the middle element, or the mean of the two middle ones.
  const size_t mid = e.size() / 2;
  s.median = e.size() % 2 ? e[mid] : 0.5 * (e[mid - 1] + e[mid]);
  return s;
}

Result<Sim3> ComputeAlignment(const MatchedPoses& matched, const PoseErrorOptions& config) {
  if (config.align == Alignment::kNone) return Sim3{};
  // trajectory.align(n): Umeyama on the first n positions, estimate -> reference.
  const size_t n = config.n_to_align < 0
                       ? matched.size()
                       : std::min(matched.size(), static_cast<size_t>(config.n_to_align));
  Eigen::Matrix3Xd src(3, n), dst(3, n);
  for (size_t k = 0; k < n; ++k) {
    src.col(static_cast<long>(k)) = matched.T_est[k].translation();
    dst.col(static_cast<long>(k)) = matched.T_ref[k].translation();
  }
  return Umeyama(src, dst, config.align == Alignment::kSim3);
}

Eigen::Isometry3d ApplyAlignment(const Sim3& a, const Eigen::Isometry3d& T) {
  Eigen::Isometry3d out = Eigen::Isometry3d::Identity();
  out.linear() = a.R * T.linear();
  out.translation() = a * T.translation();
  return out;
}

Result<EvalResult> ComputeApe(const MatchedPoses& matched, const PoseErrorOptions& config) {
  std::string why;
  if (!config.IsValid(&why)) return Invalid(why);
  EvalResult r;
  auto a = ComputeAlignment(matched, config);
  if (!a.ok()) return a.error();
  r.alignment = *a;
  r.matched = matched.size();
  for (size_t k = 0; k < matched.size(); ++k) {
    const Eigen::Isometry3d P = ApplyAlignment(r.alignment, matched.T_est[k]);
    const Eigen::Isometry3d& Q = matched.T_ref[k];
    // evo: translation part as |p_est - p_ref|, otherwise E = P^-1 Q.
    r.errors.push_back(config.relation == PoseRelation::kTranslation
                           ? (P.translation() - Q.translation()).norm()
                           : PoseError(P.inverse() * Q, config.relation));
  }
  r.stats = ComputeStats(r.errors);
  return r;
}

Result<EvalResult> ComputeRpe(const MatchedPoses& matched, const PoseErrorOptions& config) {
  std::string why;
  if (!config.IsValid(&why)) return Invalid(why);
  EvalResult r;
  auto a = ComputeAlignment(matched, config);
  if (!a.ok()) return a.error();
  r.alignment = *a;
  r.matched = matched.size();
  std::vector<Eigen::Isometry3d> P;
  P.reserve(matched.size());
  for (const auto& T : matched.T_est) P.push_back(ApplyAlignment(r.alignment, T));
  // Pairs are chosen on the (aligned) estimate, as evo's id_pairs_from_delta.
  const auto pairs =
      config.delta_unit == DeltaUnit::kFrames
          ? PairsByIndex(P.size(), static_cast<size_t>(config.delta), config.all_pairs)
          : PairsByPath(P, config.delta, config.delta * config.rel_delta_tol, config.all_pairs);
  if (pairs.empty()) {
    return Invalid("delta = " + Num(config.delta) + " produced no pose pairs; try a smaller delta");
  }
  const auto& Q = matched.T_ref;
  for (const auto& [i, j] : pairs) {
    // rpe_base (TUM RGB-D benchmark notation): E = (Q_i^-1 Q_j)^-1 (P_i^-1 P_j).
    const Eigen::Isometry3d E = (Q[i].inverse() * Q[j]).inverse() * (P[i].inverse() * P[j]);
    r.errors.push_back(PoseError(E, config.relation));
  }
  r.stats = ComputeStats(r.errors);
  return r;
}

double RotationAngleRad(const Eigen::Matrix3d& R) { return Eigen::AngleAxisd(R).angle(); }

}  // namespace strata::ingest
