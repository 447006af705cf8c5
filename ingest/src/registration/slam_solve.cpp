// The solve of one iteration of strata slam (slam_solve.h): correspondences between
// overlapping passes, the linearised point-to-plane rows and the priors in sparse normal
// equations, and the sparse solve.
#include "slam_solve.h"

#include <tbb/parallel_for.h>

#include <Eigen/Dense>
#include <Eigen/Sparse>
#include <algorithm>
#include <cmath>
#include <unordered_map>

namespace strata::ingest::slam_detail {

namespace {

using Mat6 = Eigen::Matrix<double, 6, 6>;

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

/// The correspondences of one iteration, in pass pair and point order, with their
/// absolute residuals and the sum of their squares.
struct Correspondences {
  std::vector<Corr> rows;
  std::vector<float> abs_r;
  std::vector<float> pair_scale;  // per row, of its pass pair; 0: too few rows
  double sum_sq = 0;
};

/// The hash grids of the passes at their current positions; the normals on the first
/// iteration only.
void RebuildGrids(SlamState& s, const SlamOptions& o, int iter) {
  tbb::parallel_for(size_t{0}, s.clouds.size(), [&](size_t i) {
    s.clouds[i].Rebuild(s.cell_m);
    if (iter == 0) s.clouds[i].Normals(o.normal_neighbours, s.normal_radius);
  });
}

/// Appends to `out` the correspondences of pass i's points in pass j (the nearest point
/// within max_corr_dist_m, where it is planar) and the pair's robust scale per row.
/// `found` is scratch space.
void MatchPair(const std::vector<PassCloud>& clouds, size_t i, size_t j, const SlamOptions& o,
               double max_d2, std::vector<Corr>& found, Correspondences& out) {
  constexpr size_t kMinPairRows = 200;
  std::vector<Corr>& rows = out.rows;
  std::vector<float>& abs_r = out.abs_r;
  std::vector<float>& pair_scale = out.pair_scale;
  const PassCloud& src = clouds[i];
  const PassCloud& dst = clouds[j];
  Eigen::AlignedBox3d reach = dst.box;
  reach.min().array() -= o.max_corr_dist_m;
  reach.max().array() += o.max_corr_dist_m;
  if (!reach.intersects(src.box)) return;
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
      found[s] = {static_cast<uint32_t>(i), static_cast<uint32_t>(s), static_cast<uint32_t>(j),
                  static_cast<uint32_t>(q_index), static_cast<float>(r0)};
    }
  });
  const size_t first = rows.size();
  for (const Corr& c : found) {
    if (std::isnan(c.r0)) continue;
    rows.push_back(c);
    out.sum_sq += double{c.r0} * c.r0;
    abs_r.push_back(std::abs(c.r0));
  }
  // The robust scale of this pair's residuals (1.4826 x the median): a pass that
  // drifted has residuals far above the noise, all of one sign, and a Huber
  // threshold and gate set by the well-aligned pairs would let it move only a
  // little per iteration.
  if (rows.size() - first >= kMinPairRows) {
    std::vector<float> pair_abs(abs_r.begin() + static_cast<std::ptrdiff_t>(first), abs_r.end());
    auto mid = pair_abs.begin() + static_cast<std::ptrdiff_t>(pair_abs.size() / 2);
    std::nth_element(pair_abs.begin(), mid, pair_abs.end());
    pair_scale.resize(rows.size(), 1.4826f * *mid);
  } else {
    pair_scale.resize(rows.size(), 0.0f);  // the global scale
  }
}

/// The correspondences of every pass in each later pass whose box it reaches.
Correspondences FindCorrespondences(const std::vector<PassCloud>& clouds, const SlamOptions& o) {
  Correspondences out;
  const double max_d2 = o.max_corr_dist_m * o.max_corr_dist_m;
  std::vector<Corr> found;
  for (size_t i = 0; i < clouds.size(); ++i)
    for (size_t j = i + 1; j < clouds.size(); ++j) MatchPair(clouds, i, j, o, max_d2, found, out);
  return out;
}

/// The residuals' RMS and median |r| into the iteration's report (reorders `abs_r`).
void ResidualStats(Correspondences& c, SlamIteration& it_rep) {
  std::vector<float>& abs_r = c.abs_r;
  it_rep.residual_rms_m = std::sqrt(c.sum_sq / static_cast<double>(it_rep.correspondences));
  std::nth_element(abs_r.begin(), abs_r.begin() + static_cast<std::ptrdiff_t>(abs_r.size() / 2),
                   abs_r.end());
  it_rep.residual_median_m = abs_r[abs_r.size() / 2];
}

/// The normal equations H dx = -g over N blocks of six unknowns: H as 6 x 6 blocks by
/// (row block, column block), g dense.
struct NormalEquations {
  int N;
  std::unordered_map<int64_t, Mat6> blocks;
  Eigen::VectorXd g;
  explicit NormalEquations(int n) : N(n), g(Eigen::VectorXd::Zero(6 * n)) {}
  /// The block (a, b), zero when new.
  Mat6& Block(int a, int b) {
    auto [it, fresh] = blocks.try_emplace(static_cast<int64_t>(a) * N + b);
    if (fresh) it->second.setZero();
    return it->second;
  }
};

/// Consecutive rows mostly involve the same (up to) five nodes (four of the trajectory
/// and the boresight): they are summed in a dense 30 x 30 block of those nodes, which
/// is added to the sparse blocks only when the nodes change (a hash lookup per node
/// pair and row was most of the solve's time).
struct Frame {
  using MatFrame = Eigen::Matrix<double, 6 * kRowNodes, 6 * kRowNodes>;
  using VecFrame = Eigen::Matrix<double, 6 * kRowNodes, 1>;
  int frame[kRowNodes];
  int frame_n = 0;
  MatFrame H_frame = MatFrame::Zero();
  VecFrame g_frame = VecFrame::Zero();

  /// Adds the frame to the normal equations and empties it.
  void Flush(NormalEquations& eq) {
    const MatFrame full = H_frame.selfadjointView<Eigen::Upper>();
    for (int x = 0; x < frame_n; ++x) {
      eq.g.segment<6>(6 * frame[x]) += g_frame.segment<6>(6 * x);
      for (int y = 0; y < frame_n; ++y)
        eq.Block(frame[x], frame[y]) += full.block<6, 6>(6 * x, 6 * y);
    }
    frame_n = 0;
    H_frame.setZero();
    g_frame.setZero();
  }

  /// Adds `row` with weight `w` and residual `r0`, first flushing the frame into `eq`
  /// when a node of the row is not in it.
  void Add(const Row& row, double w, double r0, NormalEquations& eq) {
    // The slots of the row's nodes in the frame; a node not in it starts a new frame.
    int slot[kRowNodes];
    for (int x = 0; x < row.n; ++x) {
      slot[x] = -1;
      for (int y = 0; y < frame_n; ++y)
        if (frame[y] == row.node[x]) slot[x] = y;
    }
    if (std::any_of(slot, slot + row.n, [](int v) { return v < 0; })) {
      Flush(eq);
      for (int x = 0; x < row.n; ++x) frame[x] = row.node[x], slot[x] = x;
      frame_n = row.n;
    }
    VecFrame J = VecFrame::Zero();
    for (int x = 0; x < row.n; ++x) J.segment<6>(6 * slot[x]) += row.j[x];
    H_frame.selfadjointView<Eigen::Upper>().rankUpdate(J, w);
    g_frame += (w * r0) * J;
  }
};

/// The linearised row of a correspondence: the Jacobians of both points by their nodes,
/// and the boresight's.
Row MakeRow(const SlamState& s, const Corr& corr) {
  const Nodes& nodes = s.nodes;
  const PassCloud& src = s.clouds[corr.src];
  const PassCloud& dst = s.clouds[corr.dst];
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
  if (s.KB >= 0) {
    // n . ((R d) x v) = d . R^T (v x n), v from the sensor to the sounding.
    Vec6 jb = Vec6::Zero();
    jb.head<3>() = src.q[corr.sp].cast<double>().conjugate() * (p - src.o[corr.sp]).cross(n) -
                   dst.q[corr.dp].cast<double>().conjugate() * (q - dst.o[corr.dp]).cross(n);
    row.Add(s.KB, jb);
  }
  return row;
}

/// The correspondences' rows into `eq`: outliers (a wall matched to the floor, a spike)
/// are left out and counted; Huber for the rest.
void AddCorrespondences(const SlamState& s, const Correspondences& c, const SlamOptions& o,
                        SlamIteration& it_rep, NormalEquations& eq) {
  constexpr double kHuberK = 1.345;  // the usual Huber constant, in robust sigmas
  Frame frame;
  const double global_scale = 1.4826 * it_rep.residual_median_m;
  for (size_t ri = 0; ri < c.rows.size(); ++ri) {
    const Corr& corr = c.rows[ri];
    const double r0 = corr.r0;
    const double scale = c.pair_scale[ri] > 0 ? c.pair_scale[ri] : global_scale;
    const double gate = std::max(o.outlier_gate * scale, o.huber_m);
    const double huber = std::max(o.huber_m, kHuberK * scale);
    if (std::abs(r0) > gate) {
      ++it_rep.outliers;
      continue;
    }
    const Row row = MakeRow(s, corr);
    const double w = s.point_info * (std::abs(r0) <= huber ? 1.0 : huber / std::abs(r0));
    frame.Add(row, w, r0, eq);
  }
  frame.Flush(eq);
}

/// The priors into `eq`: the boresight's (if estimated), then per node the absolute one
/// and the odometry one to the next node.
void AddPriors(const SlamState& s, NormalEquations& eq) {
  const int K = s.K, KB = s.KB;
  const Nodes& nodes = s.nodes;
  const std::vector<Vec6>& abs_info = s.abs_info;
  const Vec6& odo_info = s.odo_info;
  Eigen::VectorXd& g = eq.g;
  if (KB >= 0) {
    eq.Block(KB, KB).diagonal() += s.bore_info;
    g.segment<6>(6 * KB) += s.bore_info.cwiseProduct(s.bore_acc);
  }
  for (int k = 0; k < K; ++k) {
    eq.Block(k, k).diagonal() += abs_info[k];
    g.segment<6>(6 * k) += abs_info[k].cwiseProduct(nodes.acc[k]);
    if (k + 1 < K) {
      const Vec6 e = nodes.acc[k + 1] - nodes.acc[k];
      eq.Block(k, k).diagonal() += odo_info;
      eq.Block(k + 1, k + 1).diagonal() += odo_info;
      eq.Block(k, k + 1).diagonal() -= odo_info;
      eq.Block(k + 1, k).diagonal() -= odo_info;
      g.segment<6>(6 * k) -= odo_info.cwiseProduct(e);
      g.segment<6>(6 * (k + 1)) += odo_info.cwiseProduct(e);
    }
  }
}

/// dx from H dx = -g (SimplicialLDLT over the blocks' non-zero entries).
Result<Eigen::VectorXd> Solve(const NormalEquations& eq) {
  const int N = eq.N;
  std::vector<Eigen::Triplet<double>> trip;
  trip.reserve(eq.blocks.size() * 36);
  for (const auto& [key, m] : eq.blocks) {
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
  Eigen::VectorXd dx = solver.solve(-eq.g);
  if (!dx.allFinite())
    return MakeError(ErrorCode::kInternal, "slam: the solve did not give a finite update");
  return dx;
}

}  // namespace

Result<Eigen::VectorXd> SolveIteration(SlamState& s, const SlamOptions& o, int iter,
                                       const std::string& log_path, SlamIteration& it_rep) {
  RebuildGrids(s, o, iter);
  Correspondences c = FindCorrespondences(s.clouds, o);
  it_rep.correspondences = c.rows.size();
  if (it_rep.correspondences == 0)
    return MakeError(ErrorCode::kNotFound, "slam: no two passes of " + log_path +
                                               " overlap within " +
                                               std::to_string(o.max_corr_dist_m) + " m");
  ResidualStats(c, it_rep);
  NormalEquations eq(s.N);
  AddCorrespondences(s, c, o, it_rep, eq);
  AddPriors(s, eq);
  return Solve(eq);
}

}  // namespace strata::ingest::slam_detail
