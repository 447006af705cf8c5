// Continuous-time semi-rigid SLAM (ingest/slam.h): the passes' soundings, the nodes and
// their priors, the iterations (each solved in slam_solve.cpp, its update applied here)
// and the report.
#include "strata/ingest/slam.h"

#include <tbb/parallel_for.h>

#include "rotation.h"
#include "slam_pass_cloud.h"
#include "slam_solve.h"

#include <Eigen/Dense>
#include <algorithm>
#include <chrono>
#include <cmath>
#include <unordered_map>

namespace strata::ingest {

namespace {

using slam_detail::Nodes;
using slam_detail::PassCloud;
using slam_detail::SlamState;
using slam_detail::Vec6;

/// Per pass: one point per voxel (the first), so that dense passes do not dominate.
PassCloud Subsample(const TimedPoints& in, double voxel, const PoseTrajectory& poses) {
  PassCloud out;
  std::unordered_map<uint64_t, char> seen;
  seen.reserve(in.points.size() / 4);
  for (size_t i = 0; i < in.points.size(); ++i) {
    const Eigen::Vector3f& x = in.points[i];
    auto key = [&](float v) {
      return static_cast<uint64_t>(static_cast<int64_t>(std::floor(v / voxel)) & 0x1fffff);
    };
    const uint64_t k = key(x.x()) << 42 | key(x.y()) << 21 | key(x.z());
    if (!seen.emplace(k, 1).second) continue;
    out.p.push_back(x.cast<double>());
    out.t.push_back(in.t_s[i]);
    out.o.push_back(in.origins[i].cast<double>());
    if (out.t.size() > 1 && out.t[out.t.size() - 2] == in.t_s[i]) {
      out.q.push_back(out.q.back());  // the same scan
    } else {
      const auto pose = poses.At(in.t_s[i], 1e12);
      out.q.push_back(pose ? pose->q_map_body.cast<float>() : Eigen::Quaternionf::Identity());
    }
  }
  return out;
}

/// The options in range and a trajectory of at least one node spacing.
Result<void> CheckInputs(const PoseTrajectory& poses, const SlamOptions& o) {
  if (std::string why; !o.IsValid(&why))
    return MakeError(ErrorCode::kInvalidArgument, "slam options: " + why);
  if (poses.size() < 2 || poses.back_time() - poses.front_time() < o.node_spacing_s)
    return MakeError(ErrorCode::kInvalidArgument,
                     "slam: the trajectory is shorter than one node spacing");
  return {};
}

/// The soundings of the log's used passes, each subsampled; their counts into `rep`.
Result<std::vector<PassCloud>> ReadPasses(const std::string& log_path, const PoseTrajectory& poses,
                                          const SlamOptions& o, SlamReport& rep) {
  std::vector<ConsistencyPass> passes = SplitPasses(poses, o.consistency);
  ScanPrepStats stats;
  auto timed = TimedPointsByPass(log_path, poses, passes, o.consistency.prep, &stats);
  if (!timed) return timed.error();
  if (stats.no_pose * 10 > stats.scans)
    return MakeError(ErrorCode::kInvalidArgument,
                     "slam: the trajectory does not cover the scans of " + log_path + ": " +
                         std::to_string(stats.no_pose) + " of " + std::to_string(stats.scans) +
                         " scans have no pose");
  std::vector<PassCloud> clouds;
  for (size_t k = 0; k < timed->size(); ++k) {
    if (!passes[k].used || (*timed)[k].points.empty()) continue;
    rep.points += (*timed)[k].points.size();
    clouds.push_back(Subsample((*timed)[k], o.voxel_m, poses));
    rep.points_subsampled += clouds.back().p.size();
  }
  timed->clear();
  rep.passes_used = clouds.size();
  if (clouds.size() < 2)
    return MakeError(ErrorCode::kNotFound,
                     "slam: fewer than two passes with soundings in " + log_path);
  return clouds;
}

/// Nodes every node spacing from the trajectory's start, and one at its end, at the
/// trajectory's positions, with no correction yet.
Nodes MakeNodes(const PoseTrajectory& poses, const SlamOptions& o) {
  Nodes nodes;
  nodes.t0 = poses.front_time();
  nodes.spacing = o.node_spacing_s;
  for (double t = nodes.t0; t < poses.back_time() - 0.25 * o.node_spacing_s; t += o.node_spacing_s)
    nodes.t.push_back(t);
  nodes.t.push_back(poses.back_time());
  for (double t : nodes.t) nodes.c.push_back(poses.At(t, 1e12)->p_map);
  nodes.acc.assign(nodes.size(), Vec6::Zero());
  return nodes;
}

/// The absolute prior's information per node, [w v] order: the sigmas at the node's time,
/// floored.
std::vector<Vec6> AbsoluteInfo(const Nodes& nodes, const SlamOptions& o) {
  std::vector<Vec6> abs_info(nodes.size());
  for (size_t k = 0; k < nodes.size(); ++k) {
    const PoseSigma s = SigmaAt(o.prior_sigmas, nodes.t[k], o.default_sigma);
    for (int i = 0; i < 3; ++i) {
      abs_info[k](i) = 1 / std::pow(std::max(s.rot_rad(i), o.min_sigma_rot_rad), 2);
      abs_info[k](3 + i) = 1 / std::pow(std::max(s.pos_m(i), o.min_sigma_pos_m), 2);
    }
  }
  return abs_info;
}

/// A node update d = [w v] about the node's centre c: x -> R(w) (x - c) + c + v.
struct Motion {
  Eigen::Matrix3d R;
  Eigen::Vector3d c, v;
  Motion(const Vec6& d, const Eigen::Vector3d& centre) : c(centre), v(d.tail<3>()) {
    R = rotation::ExpQ(d.head<3>()).toRotationMatrix();
  }
  Eigen::Vector3d operator()(const Eigen::Vector3d& x) const { return R * (x - c) + c + v; }
};

/// `x` at `time` under the node motions (interpolated between its two nodes).
Eigen::Vector3d Apply(const Nodes& nodes, const std::vector<Motion>& motion, double time,
                      const Eigen::Vector3d& x) {
  int a, b;
  double ua, ub;
  nodes.Weights(time, a, ua, b, ub);
  return ua * motion[a](x) + ub * motion[b](x);
}

/// One iteration's update: per node, and the boresight's rotation step (zero without it).
struct Update {
  std::vector<Vec6> delta;
  Eigen::Vector3d bore_delta = Eigen::Vector3d::Zero();
};

/// The update from `dx`, added to the nodes' and the boresight's accumulated corrections;
/// its largest steps into the iteration's report.
Update TakeUpdate(SlamState& s, const Eigen::VectorXd& dx, SlamIteration& it_rep) {
  Update u;
  std::vector<Vec6>& delta = u.delta;
  delta.resize(s.nodes.size());
  for (int k = 0; k < s.K; ++k) {
    delta[k] = dx.segment<6>(6 * k);
    s.nodes.acc[k] += delta[k];
    it_rep.max_update_rot_rad = std::max(it_rep.max_update_rot_rad, delta[k].head<3>().norm());
    it_rep.max_update_pos_m = std::max(it_rep.max_update_pos_m, delta[k].tail<3>().norm());
  }
  if (s.KB >= 0) {
    u.bore_delta = dx.segment<3>(6 * s.KB);
    s.bore_acc.head<3>() += u.bore_delta;
    it_rep.max_update_rot_rad = std::max(it_rep.max_update_rot_rad, u.bore_delta.norm());
  }
  return u;
}

/// Applies the update: soundings (with their origins and attitudes), output poses, then
/// the node centres.
void ApplyUpdate(SlamState& state, const Update& u) {
  const int K = state.K, KB = state.KB;
  Nodes& nodes = state.nodes;
  const std::vector<Vec6>& delta = u.delta;
  const Eigen::Vector3d& bore_delta = u.bore_delta;
  std::vector<Motion> motion;
  motion.reserve(nodes.size());
  for (int k = 0; k < K; ++k) motion.emplace_back(delta[k], nodes.c[k]);
  for (auto& c : state.clouds)
    tbb::parallel_for(tbb::blocked_range<size_t>(0, c.p.size(), 4096), [&](const auto& r) {
      for (size_t s = r.begin(); s != r.end(); ++s) {
        c.p[s] = Apply(nodes, motion, c.t[s], c.p[s]);
        c.o[s] = Apply(nodes, motion, c.t[s], c.o[s]);
        if (KB < 0) continue;
        // The body turns with its nodes; the beam from the sensor turns by the boresight
        // step in the body frame: x = o + R Exp(d) R^T (x - o).
        int a, b;
        double ua, ub;
        nodes.Weights(c.t[s], a, ua, b, ub);
        const Eigen::Vector3d w = ua * delta[a].head<3>() + ub * delta[b].head<3>();
        const Eigen::Quaterniond R = (rotation::ExpQ(w) * c.q[s].cast<double>()).normalized();
        c.q[s] = R.cast<float>();
        c.p[s] = c.o[s] + R * (rotation::ExpQ(bore_delta) * (R.conjugate() * (c.p[s] - c.o[s])));
      }
    });
  std::vector<Pose>& out_poses = state.out_poses;
  const std::vector<double>& out_t = state.out_t;
  for (size_t s = 0; s < out_poses.size(); ++s) {
    int a, b;
    double ua, ub;
    nodes.Weights(out_t[s], a, ua, b, ub);
    Pose& P = out_poses[s];
    const Eigen::Vector3d w = ua * delta[a].head<3>() + ub * delta[b].head<3>();
    P.p_map = Apply(nodes, motion, out_t[s], P.p_map);
    if (w.norm() > 0)
      P.q_map_body = (Eigen::Quaterniond(Eigen::AngleAxisd(w.norm(), w / w.norm())) * P.q_map_body)
                         .normalized();
  }
  for (int k = 0; k < K; ++k) nodes.c[k] = motion[k](nodes.c[k]);
}

/// The corrected trajectory, the largest corrections and the boresight into `result`.
void WriteResult(SlamState& s, SlamResult& result) {
  SlamReport& rep = result.report;
  for (const Vec6& a : s.nodes.acc) {
    rep.max_correction_rot_rad = std::max(rep.max_correction_rot_rad, a.head<3>().norm());
    rep.max_correction_pos_m = std::max(rep.max_correction_pos_m, a.tail<3>().norm());
  }
  result.trajectory = PoseTrajectory(s.out_t, std::move(s.out_poses));
  rep.boresight_estimated = s.KB >= 0;
  rep.boresight_rad = s.bore_acc.head<3>();
}

/// The consistency of the input trajectory and of the corrected one (with the boresight
/// found) into the report, when both evaluate.
void CompareConsistency(const std::string& log_path, const PoseTrajectory& poses,
                        const SlamOptions& o, SlamResult& result) {
  SlamReport& rep = result.report;
  auto before = EvaluateConsistency(log_path, poses, o.consistency);
  ConsistencyOptions with_boresight = o.consistency;
  with_boresight.prep.boresight_rad += rep.boresight_rad;
  auto after = EvaluateConsistency(log_path, result.trajectory, with_boresight);
  if (before && after) {
    rep.consistency_evaluated = true;
    rep.consistency_before = *before;
    rep.consistency_after = *after;
  }
}

}  // namespace

namespace slam_detail {

SlamState::SlamState(const PoseTrajectory& poses, const SlamOptions& o,
                     std::vector<PassCloud> passes)
    : clouds(std::move(passes)), out_poses(poses.poses()), out_t(poses.times()) {
  nodes = MakeNodes(poses, o);
  K = static_cast<int>(nodes.size());
  KB = o.estimate_boresight ? K : -1;
  N = o.estimate_boresight ? K + 1 : K;
  bore_acc = Vec6::Zero();
  bore_info << Eigen::Vector3d::Constant(1 / (o.boresight_sigma_rad * o.boresight_sigma_rad)),
      Eigen::Vector3d::Constant(1e12);
  abs_info = AbsoluteInfo(nodes, o);
  odo_info << Eigen::Vector3d::Constant(1 / (o.odo_sigma_rot_rad * o.odo_sigma_rot_rad)),
      Eigen::Vector3d::Constant(1 / (o.odo_sigma_pos_m * o.odo_sigma_pos_m));
  point_info = 1 / (o.point_sigma_m * o.point_sigma_m);
  normal_radius = 4 * o.voxel_m;
  cell_m = std::max(o.max_corr_dist_m, normal_radius);
}

}  // namespace slam_detail

PoseSigma SigmaAt(const std::vector<PoseSigma>& s, double t, const PoseSigma& def) {
  if (s.empty()) return def;
  auto it = std::lower_bound(s.begin(), s.end(), t,
                             [](const PoseSigma& a, double time) { return a.t_s < time; });
  if (it == s.begin()) return s.front();
  if (it == s.end()) return s.back();
  const PoseSigma& b = *it;
  const PoseSigma& a = *(it - 1);
  const double u = b.t_s > a.t_s ? (t - a.t_s) / (b.t_s - a.t_s) : 0;
  PoseSigma out;
  out.t_s = t;
  out.pos_m = (1 - u) * a.pos_m + u * b.pos_m;
  out.rot_rad = (1 - u) * a.rot_rad + u * b.rot_rad;
  return out;
}

Result<SlamResult> CorrectDrift(const std::string& log_path, const PoseTrajectory& poses,
                                const SlamOptions& o) {
  const auto start = std::chrono::steady_clock::now();
  if (auto checked = CheckInputs(poses, o); !checked) return checked.error();
  SlamResult result;
  SlamReport& rep = result.report;
  auto clouds = ReadPasses(log_path, poses, o, rep);
  if (!clouds) return clouds.error();
  SlamState s(poses, o, std::move(*clouds));
  rep.nodes = s.nodes.size();
  for (int iter = 0; iter < o.iterations; ++iter) {
    SlamIteration it_rep;
    auto dx = slam_detail::SolveIteration(s, o, iter, log_path, it_rep);
    if (!dx) return dx.error();
    const Update u = TakeUpdate(s, *dx, it_rep);
    ApplyUpdate(s, u);
    rep.iterations.push_back(it_rep);
    if (it_rep.max_update_pos_m < o.min_update_m &&
        it_rep.max_update_rot_rad * 10 < o.min_update_m)  // 1 mm per 10 m lever
      break;
  }
  WriteResult(s, result);
  if (o.evaluate_consistency) CompareConsistency(log_path, poses, o, result);
  rep.seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
  return result;
}

}  // namespace strata::ingest
