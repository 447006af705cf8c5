#include "strata/mapping/heightmap.h"

#include <algorithm>
#include <limits>

namespace strata::mapping {

Heightmap ExtractTopSurface(const TsdfVolume& volume, float min_weight,
                            const openvdb::CoordBBox* region) {
  Heightmap h;
  h.cell_m = volume.config().voxel_m;
  const auto sdf = volume.sdf();
  const auto weight = volume.weight();
  openvdb::CoordBBox bbox = sdf->evalActiveVoxelBoundingBox();
  if (bbox.empty()) return h;
  if (region) {
    const openvdb::Coord lo(std::max(bbox.min().x(), region->min().x()),
                            std::max(bbox.min().y(), region->min().y()), bbox.min().z());
    const openvdb::Coord hi(std::min(bbox.max().x(), region->max().x()),
                            std::min(bbox.max().y(), region->max().y()), bbox.max().z());
    if (lo.x() > hi.x() || lo.y() > hi.y()) return h;
    bbox = openvdb::CoordBBox(lo, hi);
  }
  h.i0 = bbox.min().x();
  h.j0 = bbox.min().y();
  h.nx = bbox.max().x() - h.i0 + 1;
  h.ny = bbox.max().y() - h.j0 + 1;
  const float nan = std::numeric_limits<float>::quiet_NaN();
  h.z_m.assign(static_cast<size_t>(h.nx) * h.ny, nan);
  h.weight.assign(h.z_m.size(), 0.0f);
  auto sdf_acc = sdf->getConstAccessor();
  auto w_acc = weight->getConstAccessor();
  // Every valid voxel in front of the surface whose lower neighbour is valid and behind,
  // leaf by leaf (leaves outside the columns asked for are skipped whole).
  for (auto leaf = sdf->tree().cbeginLeaf(); leaf; ++leaf) {
    if (!bbox.hasOverlap(leaf->getNodeBoundingBox())) continue;
    for (auto it = leaf->cbeginValueOn(); it; ++it) {
      const float d_up = *it;
      if (!(d_up > 0)) continue;
      const openvdb::Coord up = it.getCoord();
      if (!bbox.isInside(up)) continue;
      const float w_up = w_acc.getValue(up);
      if (w_up < min_weight) continue;
      const openvdb::Coord lo = up.offsetBy(0, 0, -1);
      float d_lo = 0;
      if (!sdf_acc.probeValue(lo, d_lo) || !(d_lo <= 0)) continue;
      const float w_lo = w_acc.getValue(lo);
      if (w_lo < min_weight) continue;
      const double z = (lo.z() + (0.0 - d_lo) / (d_up - d_lo)) * h.cell_m;
      const size_t k = static_cast<size_t>(up.y() - h.j0) * h.nx + (up.x() - h.i0);
      if (std::isnan(h.z_m[k]) || z > h.z_m[k]) {
        h.z_m[k] = static_cast<float>(z);
        h.weight[k] = std::min(w_up, w_lo);
      }
    }
  }
  return h;
}

int64_t DropIsolatedCells(Heightmap& h, int r, double max_dev_m) {
  const std::vector<float> z = h.z_m;
  int64_t dropped = 0;
  std::vector<float> window;
  for (int j = 0; j < h.ny; ++j) {
    for (int i = 0; i < h.nx; ++i) {
      const size_t k = static_cast<size_t>(j) * h.nx + i;
      if (std::isnan(z[k])) continue;
      window.clear();
      for (int jj = std::max(0, j - r); jj <= std::min(h.ny - 1, j + r); ++jj)
        for (int ii = std::max(0, i - r); ii <= std::min(h.nx - 1, i + r); ++ii) {
          const float v = z[static_cast<size_t>(jj) * h.nx + ii];
          if (!std::isnan(v)) window.push_back(v);
        }
      if (window.size() < 4) {  // itself and at most 2 others: a stray return
        h.z_m[k] = std::numeric_limits<float>::quiet_NaN();
        h.weight[k] = 0;
        ++dropped;
        continue;
      }
      std::nth_element(window.begin(), window.begin() + window.size() / 2, window.end());
      if (std::fabs(z[k] - window[window.size() / 2]) > max_dev_m) {
        h.z_m[k] = std::numeric_limits<float>::quiet_NaN();
        h.weight[k] = 0;
        ++dropped;
      }
    }
  }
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
