// The soundings of one pass for strata slam (slam.cpp, slam_solve.cpp): points with their times,
// sensor origins and attitudes, a hash grid for the neighbour searches, and the normals.
#pragma once

#include <tbb/parallel_for.h>

#include <Eigen/Dense>
#include <Eigen/Geometry>
#include <algorithm>
#include <cmath>
#include <cstdint>
#include <unordered_map>
#include <utility>
#include <vector>

namespace strata::ingest::slam_detail {

/// The soundings of one pass, with a hash grid of cells of `cell` metres for the
/// neighbour searches (a kd-tree per query was most of the run time: FLANN opens an
/// OpenMP region for each one). The searches reach at most one cell from the query, so
/// `cell` is at least the correspondence distance and the normal radius.
struct PassCloud {
  std::vector<Eigen::Vector3d> p;
  std::vector<double> t;
  std::vector<Eigen::Vector3d> o;     // each point's sensor origin (moved with it)
  std::vector<Eigen::Quaternionf> q;  // the body attitude at its time (for the boresight)
  Eigen::AlignedBox3d box;
  std::vector<int8_t> normal_state;  // 1 ok, -1 not planar (computed once, in Normals())
  std::vector<Eigen::Vector3d> normal;

  double cell = 1;
  std::unordered_map<uint64_t, std::pair<uint32_t, uint32_t>> cells;  // key -> [begin, end)
  std::vector<uint32_t> sorted;                                       // point indices by cell

  static uint64_t Key(int64_t x, int64_t y, int64_t z) {
    const auto part = [](int64_t v) { return static_cast<uint64_t>(v + (1 << 20)) & 0x1fffff; };
    return part(x) << 42 | part(y) << 21 | part(z);
  }
  Eigen::Vector3i CellOf(const Eigen::Vector3d& x) const {
    return (x / cell).array().floor().cast<int>();
  }

  void Rebuild(double cell_m) {
    cell = cell_m;
    box.setEmpty();
    std::vector<std::pair<uint64_t, uint32_t>> keyed(p.size());
    for (size_t i = 0; i < p.size(); ++i) {
      box.extend(p[i]);
      const Eigen::Vector3i c = CellOf(p[i]);
      keyed[i] = {Key(c.x(), c.y(), c.z()), static_cast<uint32_t>(i)};
    }
    std::sort(keyed.begin(), keyed.end());
    sorted.resize(p.size());
    cells.clear();
    cells.reserve(p.size() / 4 + 1);
    for (size_t i = 0; i < keyed.size();) {
      size_t j = i;
      while (j < keyed.size() && keyed[j].first == keyed[i].first) sorted[j] = keyed[j].second, ++j;
      cells.emplace(keyed[i].first,
                    std::make_pair(static_cast<uint32_t>(i), static_cast<uint32_t>(j)));
      i = j;
    }
  }

  /// Calls f(index, squared distance) for every point in the 27 cells around `x`.
  template <class F>
  void ForNear(const Eigen::Vector3d& x, F&& f) const {
    const Eigen::Vector3i c = CellOf(x);
    for (int dx = -1; dx <= 1; ++dx)
      for (int dy = -1; dy <= 1; ++dy)
        for (int dz = -1; dz <= 1; ++dz) {
          const auto it = cells.find(Key(c.x() + dx, c.y() + dy, c.z() + dz));
          if (it == cells.end()) continue;
          for (uint32_t k = it->second.first; k < it->second.second; ++k) {
            const uint32_t i = sorted[k];
            f(i, (p[i] - x).squaredNorm());
          }
        }
  }

  /// The nearest point to `x` within sqrt(max_d2), or -1.
  int Nearest(const Eigen::Vector3d& x, double max_d2) const {
    int best = -1;
    double best_d2 = max_d2;
    ForNear(x, [&](uint32_t i, double d2) {
      if (d2 < best_d2 || (d2 == best_d2 && best >= 0 && static_cast<int>(i) < best))
        best_d2 = d2, best = static_cast<int>(i);
    });
    return best;
  }

  /// The normal of every point from its `k` nearest neighbours within `radius` (at least
  /// 5 of them, and planar: smallest eigenvalue under a tenth of the middle one), in
  /// parallel. Computed once: the corrections hardly turn a pass.
  void Normals(int k, double radius) {
    normal_state.assign(p.size(), -1);
    normal.assign(p.size(), Eigen::Vector3d::UnitZ());
    tbb::parallel_for(tbb::blocked_range<size_t>(0, p.size(), 256), [&](const auto& range) {
      std::vector<std::pair<double, uint32_t>> near;
      for (size_t i = range.begin(); i != range.end(); ++i) {
        near.clear();
        ForNear(p[i], [&](uint32_t j, double d2) {
          if (d2 <= radius * radius) near.emplace_back(d2, j);
        });
        if (near.size() < 5) continue;
        const size_t m = std::min(near.size(), static_cast<size_t>(k));
        std::partial_sort(near.begin(), near.begin() + static_cast<std::ptrdiff_t>(m), near.end());
        Eigen::Vector3d mean = Eigen::Vector3d::Zero();
        for (size_t j = 0; j < m; ++j) mean += p[near[j].second];
        mean /= static_cast<double>(m);
        Eigen::Matrix3d cov = Eigen::Matrix3d::Zero();
        for (size_t j = 0; j < m; ++j)
          cov += (p[near[j].second] - mean) * (p[near[j].second] - mean).transpose();
        Eigen::SelfAdjointEigenSolver<Eigen::Matrix3d> es(cov / static_cast<double>(m));
        const Eigen::Vector3d ev = es.eigenvalues();
        if (ev(0) < 0.1 * ev(1)) {
          normal[i] = es.eigenvectors().col(0);
          normal_state[i] = 1;
        }
      }
    });
  }
};

}  // namespace strata::ingest::slam_detail
