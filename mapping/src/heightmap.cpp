#include "strata/mapping/heightmap.h"

#include <tbb/blocked_range.h>
#include <tbb/parallel_for.h>

#include <algorithm>
#include <atomic>
#include <limits>

#include "leaves_in.h"

namespace strata::mapping {

Heightmap ExtractTopSurface(const TsdfVolume& volume, float min_weight,
                            const openvdb::CoordBBox* region) {
  Heightmap h;
  h.cell_m = volume.config().voxel_m;
  const auto sdf = volume.sdf();
  const auto weight = volume.weight();
  // The columns asked for, or those of every active voxel (a walk of the whole tree,
  // which a region spares).
  openvdb::CoordBBox bbox;
  if (region) {
    constexpr int kFar = 1 << 29;
    bbox = openvdb::CoordBBox(openvdb::Coord(region->min().x(), region->min().y(), -kFar),
                              openvdb::Coord(region->max().x(), region->max().y(), kFar));
  } else {
    bbox = sdf->evalActiveVoxelBoundingBox();
  }
  if (bbox.empty() || sdf->tree().empty()) return h;
  h.i0 = bbox.min().x();
  h.j0 = bbox.min().y();
  h.nx = bbox.max().x() - h.i0 + 1;
  h.ny = bbox.max().y() - h.j0 + 1;
  const float nan = std::numeric_limits<float>::quiet_NaN();
  h.z_m.assign(static_cast<size_t>(h.nx) * h.ny, nan);
  h.weight.assign(h.z_m.size(), 0.0f);
  auto sdf_acc = sdf->getConstAccessor();
  auto w_acc = weight->getConstAccessor();
  const auto& w_tree = weight->tree();
  // Every valid voxel in front of the surface whose lower neighbour is valid and behind,
  // leaf by leaf; the tree is descended only where it meets the columns asked for. The
  // lower neighbour is in the same leaf unless the voxel is at its bottom (z is the
  // fastest of a leaf's offsets), and the weights' leaves are the SDF's.
  ForEachLeafIn(sdf->tree(), bbox, [&](const auto& leaf) {
    const auto* w_leaf = w_tree.probeConstLeaf(leaf.origin());
    const auto& on = leaf.getValueMask();
    for (auto it = on.beginOn(); it; ++it) {
      const openvdb::Index n = it.pos();
      const float d_up = leaf.getValue(n);
      if (!(d_up > 0)) continue;
      const openvdb::Coord up = leaf.offsetToGlobalCoord(n);
      if (!bbox.isInside(up)) continue;
      const float w_up = volume.WeightOf(w_leaf ? w_leaf->getValue(n) : w_acc.getValue(up));
      if (w_up < min_weight) continue;
      const openvdb::Coord lo = up.offsetBy(0, 0, -1);
      float d_lo = 0, w_lo = 0;
      if (n & 7) {
        if (!on.isOn(n - 1)) continue;
        d_lo = leaf.getValue(n - 1);
        if (!(d_lo <= 0)) continue;
        w_lo = volume.WeightOf(w_leaf ? w_leaf->getValue(n - 1) : w_acc.getValue(lo));
      } else {
        if (!sdf_acc.probeValue(lo, d_lo) || !(d_lo <= 0)) continue;
        w_lo = volume.WeightOf(w_acc.getValue(lo));
      }
      if (w_lo < min_weight) continue;
      const double z = (lo.z() + (0.0 - d_lo) / (d_up - d_lo)) * h.cell_m;
      const size_t k = static_cast<size_t>(up.y() - h.j0) * h.nx + (up.x() - h.i0);
      if (std::isnan(h.z_m[k]) || z > h.z_m[k]) {
        h.z_m[k] = static_cast<float>(z);
        h.weight[k] = std::min(w_up, w_lo);
      }
    }
  });
  return h;
}

int64_t DropIsolatedCells(Heightmap& h, int r, double max_dev_m) {
  const std::vector<float> z = h.z_m;
  std::atomic<int64_t> dropped{0};
  // Rows in parallel; each cell reads the input copy and writes only itself.
  tbb::parallel_for(tbb::blocked_range<int>(0, h.ny), [&](const tbb::blocked_range<int>& rows) {
    std::vector<float> window;
    window.reserve(static_cast<size_t>(2 * r + 1) * (2 * r + 1));
    int64_t n_dropped = 0;
    for (int j = rows.begin(); j < rows.end(); ++j) {
      for (int i = 0; i < h.nx; ++i) {
        const size_t k = static_cast<size_t>(j) * h.nx + i;
        if (std::isnan(z[k])) continue;
        window.clear();
        float lo = z[k], hi = z[k];
        for (int jj = std::max(0, j - r); jj <= std::min(h.ny - 1, j + r); ++jj) {
          const float* row = z.data() + static_cast<size_t>(jj) * h.nx;
          for (int ii = std::max(0, i - r); ii <= std::min(h.nx - 1, i + r); ++ii) {
            if (std::isnan(row[ii])) continue;
            window.push_back(row[ii]);
            lo = std::min(lo, row[ii]), hi = std::max(hi, row[ii]);
          }
        }
        bool drop = window.size() < 4;  // itself and at most 2 others: a stray return
        // The median is within [lo, hi], and so is the cell: where that span is within
        // the tolerance (smooth ground, most cells) the median is not needed.
        if (!drop && hi - lo > max_dev_m) {
          std::nth_element(window.begin(), window.begin() + window.size() / 2, window.end());
          drop = std::fabs(z[k] - window[window.size() / 2]) > max_dev_m;
        }
        if (drop) {
          h.z_m[k] = std::numeric_limits<float>::quiet_NaN();
          h.weight[k] = 0;
          ++n_dropped;
        }
      }
    }
    dropped += n_dropped;
  });
  return dropped;
}

void FillSmallHoles(Heightmap& h, int passes, int min_neighbours) {
  for (int pass = 0; pass < passes; ++pass) {
    const std::vector<float> z = h.z_m, w = h.weight;
    for (int j = 0; j < h.ny; ++j) {
      for (int i = 0; i < h.nx; ++i) {
        const size_t k = static_cast<size_t>(j) * h.nx + i;
        if (!std::isnan(z[k])) continue;
        double sz = 0, sw = 0;
        int n = 0;
        for (int dj = -1; dj <= 1; ++dj) {
          for (int di = -1; di <= 1; ++di) {
            const int ii = i + di, jj = j + dj;
            if ((di == 0 && dj == 0) || ii < 0 || jj < 0 || ii >= h.nx || jj >= h.ny) continue;
            const size_t kk = static_cast<size_t>(jj) * h.nx + ii;
            if (std::isnan(z[kk])) continue;
            sz += z[kk];
            sw += w[kk];
            ++n;
          }
        }
        if (n < min_neighbours) continue;
        h.z_m[k] = static_cast<float>(sz / n);
        h.weight[k] = static_cast<float>(sw / n);
      }
    }
  }
}

}  // namespace strata::mapping
