// Continuous-time semi-rigid SLAM (ingest/slam.h): nodes, soundings, correspondences,
// priors and the sparse solve.
#include "strata/ingest/slam.h"

#include <tbb/parallel_for.h>

#include "rotation.h"
#include "slam_pass_cloud.h"

#include <Eigen/Dense>
#include <Eigen/Sparse>
#include <algorithm>
#include <chrono>
#include <cmath>
#include <unordered_map>

namespace strata::ingest {

namespace {

using slam_detail::PassCloud;
using Vec6 = Eigen::Matrix<double, 6, 1>;
using Mat6 = Eigen::Matrix<double, 6, 6>;

/// The nodes of the correction: times, current positions (rotation centres), and the
/// correction accumulated over the iterations [w v].
struct Nodes {
  double t0 = 0, spacing = 1;
  std::vector<double> t;
  std::vector<Eigen::Vector3d> c;
  std::vector<Vec6> acc;
  size_t size() const { return t.size(); }
  /// The two nodes around `time` and their weights (clamped at the ends).
  void Weights(double time, int& a, double& ua, int& b, double& ub) const {
    const int n = static_cast<int>(t.size());
    a = std::clamp(static_cast<int>(std::floor((time - t0) / spacing)), 0, n - 2);
    b = a + 1;
    ub = std::clamp((time - t[a]) / (t[b] - t[a]), 0.0, 1.0);
    ua = 1 - ub;
  }
};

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

/// One row of the linearised point-to-plane residual: up to four node Jacobians and the
/// boresight's.
constexpr int kRowNodes = 5;
struct Row {
  int node[kRowNodes];
  Vec6 j[kRowNodes];
  int n = 0;
  void Add(int k, const Vec6& v) {
    for (int i = 0; i < n; ++i)
      if (node[i] == k) {
        j[i] += v;
        return;
      }
    node[n] = k;
    j[n++] = v;
  }
};

/// A correspondence: point `sp` of pass `src`, point `dp` of pass `dst`, the residual.
struct Corr {
  uint32_t src, sp, dst, dp;
  float r0;
};

Vec6 Jac(const Eigen::Vector3d& x, const Eigen::Vector3d& c, const Eigen::Vector3d& n, double u) {
  Vec6 v;
  v.head<3>() = u * (x - c).cross(n);
  v.tail<3>() = u * n;
  return v;
}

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

}  // namespace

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
  if (!(o.node_spacing_s > 0.05) || !(o.voxel_m > 0.01) || !(o.max_corr_dist_m > 0) ||
      o.iterations < 1 || o.normal_neighbours < 5 || !(o.huber_m > 0) || !(o.point_sigma_m > 0) ||
      !(o.odo_sigma_pos_m > 0) || !(o.odo_sigma_rot_rad > 0) ||
      (o.estimate_boresight && !(o.boresight_sigma_rad > 0 && o.boresight_sigma_rad < 1)))
    return MakeError(ErrorCode::kInvalidArgument,
                     "slam: node spacing > 0.05 s, voxel > 0.01 m, a positive correspondence "
                     "distance, Huber threshold and sigmas, >= 1 iteration, >= 5 normal "
                     "neighbours and (with the boresight) a boresight sigma in (0, 1) rad "
                     "are needed");
  if (poses.size() < 2 || poses.back_time() - poses.front_time() < o.node_spacing_s)
    return MakeError(ErrorCode::kInvalidArgument,
                     "slam: the trajectory is shorter than one node spacing");
  SlamResult result;
  SlamReport& rep = result.report;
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

  Nodes nodes;
  nodes.t0 = poses.front_time();
  nodes.spacing = o.node_spacing_s;
  for (double t = nodes.t0; t < poses.back_time() - 0.25 * o.node_spacing_s; t += o.node_spacing_s)
    nodes.t.push_back(t);
  nodes.t.push_back(poses.back_time());
  for (double t : nodes.t) nodes.c.push_back(poses.At(t, 1e12)->p_map);
  nodes.acc.assign(nodes.size(), Vec6::Zero());
  const int K = static_cast<int>(nodes.size());
  // The boresight, if estimated, is one more "node" after the trajectory's: its rotation
  // part is the mount correction, its translation part is held at zero.
  const int KB = o.estimate_boresight ? K : -1;
  const int N = o.estimate_boresight ? K + 1 : K;
  Vec6 bore_acc = Vec6::Zero(), bore_info;
  bore_info << Eigen::Vector3d::Constant(1 / (o.boresight_sigma_rad * o.boresight_sigma_rad)),
      Eigen::Vector3d::Constant(1e12);
  rep.nodes = nodes.size();

  // Prior information per node (absolute) and per step (odometry), [w v] order.
  std::vector<Vec6> abs_info(nodes.size());
  for (size_t k = 0; k < nodes.size(); ++k) {
    const PoseSigma s = SigmaAt(o.prior_sigmas, nodes.t[k], o.default_sigma);
    for (int i = 0; i < 3; ++i) {
      abs_info[k](i) = 1 / std::pow(std::max(s.rot_rad(i), o.min_sigma_rot_rad), 2);
      abs_info[k](3 + i) = 1 / std::pow(std::max(s.pos_m(i), o.min_sigma_pos_m), 2);
    }
  }
  Vec6 odo_info;
  odo_info << Eigen::Vector3d::Constant(1 / (o.odo_sigma_rot_rad * o.odo_sigma_rot_rad)),
      Eigen::Vector3d::Constant(1 / (o.odo_sigma_pos_m * o.odo_sigma_pos_m));

  std::vector<Pose> out_poses = poses.poses();
  const std::vector<double>& out_t = poses.times();
  const double point_info = 1 / (o.point_sigma_m * o.point_sigma_m);
  const double normal_radius = 4 * o.voxel_m;
  const double cell_m = std::max(o.max_corr_dist_m, normal_radius);
  for (int iter = 0; iter < o.iterations; ++iter) {
    tbb::parallel_for(size_t{0}, clouds.size(), [&](size_t i) {
      clouds[i].Rebuild(cell_m);
      if (iter == 0) clouds[i].Normals(o.normal_neighbours, normal_radius);
    });
    std::unordered_map<int64_t, Mat6> blocks;
    Eigen::VectorXd g = Eigen::VectorXd::Zero(6 * N);
    auto block = [&](int a, int b) -> Mat6& {
      auto [it, fresh] = blocks.try_emplace(static_cast<int64_t>(a) * N + b);
      if (fresh) it->second.setZero();
      return it->second;
    };
    SlamIteration it_rep;
    double sum_sq = 0;
    std::vector<float> abs_r;
    std::vector<Corr> rows;
    const double max_d2 = o.max_corr_dist_m * o.max_corr_dist_m;
    std::vector<Corr> found;
    std::vector<float> pair_scale;  // per row, of its pass pair; 0: too few rows
    constexpr size_t kMinPairRows = 200;
    for (size_t i = 0; i < clouds.size(); ++i)
      for (size_t j = i + 1; j < clouds.size(); ++j) {
        const PassCloud& src = clouds[i];
        const PassCloud& dst = clouds[j];
        Eigen::AlignedBox3d reach = dst.box;
        reach.min().array() -= o.max_corr_dist_m;
        reach.max().array() += o.max_corr_dist_m;
        if (!reach.intersects(src.box)) continue;
        // In parallel into one slot per source point, then kept in point order, so that
        // the sums below do not depend on the thread count.
        found.assign(src.p.size(), Corr{0, 0, 0, 0, NAN});
        tbb::parallel_for(tbb::blocked_range<size_t>(0, src.p.size(), 512), [&](const auto& r) {
          for (size_t s = r.begin(); s != r.end(); ++s) {
            const Eigen::Vector3d& p = src.p[s];
            if (!reach.contains(p)) continue;
            const int q_index = dst.Nearest(p, max_d2);
            if (q_index < 0 || dst.normal_state[q_index] != 1) continue;
            const double r0 = dst.normal[q_index].dot(p - dst.p[q_index]);
            found[s] = {static_cast<uint32_t>(i), static_cast<uint32_t>(s),
                        static_cast<uint32_t>(j), static_cast<uint32_t>(q_index),
                        static_cast<float>(r0)};
          }
        });
        const size_t first = rows.size();
        for (const Corr& c : found) {
          if (std::isnan(c.r0)) continue;
          rows.push_back(c);
          sum_sq += double{c.r0} * c.r0;
          abs_r.push_back(std::abs(c.r0));
        }
        // The robust scale of this pair's residuals (1.4826 x the median): a pass that
        // drifted has residuals far above the noise, all of one sign, and a Huber
        // threshold and gate set by the well-aligned pairs would let it move only a
        // little per iteration.
        if (rows.size() - first >= kMinPairRows) {
          std::vector<float> pair_abs(abs_r.begin() + static_cast<std::ptrdiff_t>(first),
                                      abs_r.end());
          auto mid = pair_abs.begin() + static_cast<std::ptrdiff_t>(pair_abs.size() / 2);
          std::nth_element(pair_abs.begin(), mid, pair_abs.end());
          pair_scale.resize(rows.size(), 1.4826f * *mid);
        } else {
          pair_scale.resize(rows.size(), 0.0f);  // the global scale
        }
      }
    it_rep.correspondences = rows.size();
    if (it_rep.correspondences == 0)
      return MakeError(ErrorCode::kNotFound, "slam: no two passes of " + log_path +
                                                 " overlap within " +
                                                 std::to_string(o.max_corr_dist_m) + " m");
    it_rep.residual_rms_m = std::sqrt(sum_sq / static_cast<double>(it_rep.correspondences));
    std::nth_element(abs_r.begin(), abs_r.begin() + static_cast<std::ptrdiff_t>(abs_r.size() / 2),
                     abs_r.end());
    it_rep.residual_median_m = abs_r[abs_r.size() / 2];
    // Outliers (a wall matched to the floor, a spike) are left out; Huber for the rest.
    // Consecutive rows mostly involve the same (up to) five nodes (four of the trajectory
    // and the boresight): they are summed in a dense 30 x 30 block of those nodes, which
    // is added to the sparse blocks only when the nodes change (a hash lookup per node
    // pair and row was most of the solve's time).
    constexpr double kHuberK = 1.345;  // the usual Huber constant, in robust sigmas
    using MatFrame = Eigen::Matrix<double, 6 * kRowNodes, 6 * kRowNodes>;
    using VecFrame = Eigen::Matrix<double, 6 * kRowNodes, 1>;
    int frame[kRowNodes];
    int frame_n = 0;
    MatFrame H_frame = MatFrame::Zero();
    VecFrame g_frame = VecFrame::Zero();
    const auto flush = [&] {
      const MatFrame full = H_frame.selfadjointView<Eigen::Upper>();
      for (int x = 0; x < frame_n; ++x) {
        g.segment<6>(6 * frame[x]) += g_frame.segment<6>(6 * x);
        for (int y = 0; y < frame_n; ++y)
          block(frame[x], frame[y]) += full.block<6, 6>(6 * x, 6 * y);
      }
      frame_n = 0;
      H_frame.setZero();
      g_frame.setZero();
    };
    const double global_scale = 1.4826 * it_rep.residual_median_m;
    for (size_t ri = 0; ri < rows.size(); ++ri) {
      const Corr& corr = rows[ri];
      const double r0 = corr.r0;
      const double scale = pair_scale[ri] > 0 ? pair_scale[ri] : global_scale;
      const double gate = std::max(o.outlier_gate * scale, o.huber_m);
      const double huber = std::max(o.huber_m, kHuberK * scale);
      if (std::abs(r0) > gate) {
        ++it_rep.outliers;
        continue;
      }
      const PassCloud& src = clouds[corr.src];
      const PassCloud& dst = clouds[corr.dst];
      const Eigen::Vector3d& p = src.p[corr.sp];
      const Eigen::Vector3d& q = dst.p[corr.dp];
      const Eigen::Vector3d& n = dst.normal[corr.dp];
      Row row;
      int a, b;
      double ua, ub;
      nodes.Weights(src.t[corr.sp], a, ua, b, ub);
      row.Add(a, Jac(p, nodes.c[a], n, ua));
      row.Add(b, Jac(p, nodes.c[b], n, ub));
      nodes.Weights(dst.t[corr.dp], a, ua, b, ub);
      row.Add(a, -Jac(q, nodes.c[a], n, ua));
      row.Add(b, -Jac(q, nodes.c[b], n, ub));
      if (KB >= 0) {
        // n . ((R d) x v) = d . R^T (v x n), v from the sensor to the sounding.
        Vec6 jb = Vec6::Zero();
        jb.head<3>() = src.q[corr.sp].cast<double>().conjugate() * (p - src.o[corr.sp]).cross(n) -
                       dst.q[corr.dp].cast<double>().conjugate() * (q - dst.o[corr.dp]).cross(n);
        row.Add(KB, jb);
      }
      const double w = point_info * (std::abs(r0) <= huber ? 1.0 : huber / std::abs(r0));
      // The slots of the row's nodes in the frame; a node not in it starts a new frame.
      int slot[kRowNodes];
      for (int x = 0; x < row.n; ++x) {
        slot[x] = -1;
        for (int y = 0; y < frame_n; ++y)
          if (frame[y] == row.node[x]) slot[x] = y;
      }
      if (std::any_of(slot, slot + row.n, [](int v) { return v < 0; })) {
        flush();
        for (int x = 0; x < row.n; ++x) frame[x] = row.node[x], slot[x] = x;
        frame_n = row.n;
      }
      VecFrame J = VecFrame::Zero();
      for (int x = 0; x < row.n; ++x) J.segment<6>(6 * slot[x]) += row.j[x];
      H_frame.selfadjointView<Eigen::Upper>().rankUpdate(J, w);
      g_frame += (w * r0) * J;
    }
    flush();
    if (KB >= 0) {
      block(KB, KB).diagonal() += bore_info;
      g.segment<6>(6 * KB) += bore_info.cwiseProduct(bore_acc);
    }
    for (int k = 0; k < K; ++k) {
      block(k, k).diagonal() += abs_info[k];
      g.segment<6>(6 * k) += abs_info[k].cwiseProduct(nodes.acc[k]);
      if (k + 1 < K) {
        const Vec6 e = nodes.acc[k + 1] - nodes.acc[k];
        block(k, k).diagonal() += odo_info;
        block(k + 1, k + 1).diagonal() += odo_info;
        block(k, k + 1).diagonal() -= odo_info;
        block(k + 1, k).diagonal() -= odo_info;
        g.segment<6>(6 * k) -= odo_info.cwiseProduct(e);
        g.segment<6>(6 * (k + 1)) += odo_info.cwiseProduct(e);
      }
    }
    std::vector<Eigen::Triplet<double>> trip;
    trip.reserve(blocks.size() * 36);
    for (const auto& [key, m] : blocks) {
      const int a = static_cast<int>(key / N), b = static_cast<int>(key % N);
      for (int r = 0; r < 6; ++r)
        for (int c = 0; c < 6; ++c)
          if (m(r, c) != 0) trip.emplace_back(6 * a + r, 6 * b + c, m(r, c));
    }
    Eigen::SparseMatrix<double> H(6 * N, 6 * N);
    H.setFromTriplets(trip.begin(), trip.end());
    Eigen::SimplicialLDLT<Eigen::SparseMatrix<double>> solver(H);
    if (solver.info() != Eigen::Success)
      return MakeError(ErrorCode::kInternal, "slam: the normal equations are singular");
    const Eigen::VectorXd dx = solver.solve(-g);
    if (!dx.allFinite())
      return MakeError(ErrorCode::kInternal, "slam: the solve did not give a finite update");
    std::vector<Vec6> delta(nodes.size());
    for (int k = 0; k < K; ++k) {
      delta[k] = dx.segment<6>(6 * k);
      nodes.acc[k] += delta[k];
      it_rep.max_update_rot_rad = std::max(it_rep.max_update_rot_rad, delta[k].head<3>().norm());
      it_rep.max_update_pos_m = std::max(it_rep.max_update_pos_m, delta[k].tail<3>().norm());
    }
    Eigen::Vector3d bore_delta = Eigen::Vector3d::Zero();
    if (KB >= 0) {
      bore_delta = dx.segment<3>(6 * KB);
      bore_acc.head<3>() += bore_delta;
      it_rep.max_update_rot_rad = std::max(it_rep.max_update_rot_rad, bore_delta.norm());
    }
    // Apply: soundings, output poses, then the node centres.
    std::vector<Motion> motion;
    motion.reserve(nodes.size());
    for (int k = 0; k < K; ++k) motion.emplace_back(delta[k], nodes.c[k]);
    for (auto& c : clouds)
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
    for (size_t s = 0; s < out_poses.size(); ++s) {
      int a, b;
      double ua, ub;
      nodes.Weights(out_t[s], a, ua, b, ub);
      Pose& P = out_poses[s];
      const Eigen::Vector3d w = ua * delta[a].head<3>() + ub * delta[b].head<3>();
      P.p_map = Apply(nodes, motion, out_t[s], P.p_map);
      if (w.norm() > 0)
        P.q_map_body =
            (Eigen::Quaterniond(Eigen::AngleAxisd(w.norm(), w / w.norm())) * P.q_map_body)
                .normalized();
    }
    for (int k = 0; k < K; ++k) nodes.c[k] = motion[k](nodes.c[k]);
    rep.iterations.push_back(it_rep);
    if (it_rep.max_update_pos_m < o.min_update_m &&
        it_rep.max_update_rot_rad * 10 < o.min_update_m)  // 1 mm per 10 m lever
      break;
  }
  for (const Vec6& a : nodes.acc) {
    rep.max_correction_rot_rad = std::max(rep.max_correction_rot_rad, a.head<3>().norm());
    rep.max_correction_pos_m = std::max(rep.max_correction_pos_m, a.tail<3>().norm());
  }
  result.trajectory = PoseTrajectory(out_t, std::move(out_poses));
  rep.boresight_estimated = KB >= 0;
  rep.boresight_rad = bore_acc.head<3>();
  if (o.evaluate_consistency) {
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
  rep.seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
  return result;
}

}  // namespace strata::ingest
