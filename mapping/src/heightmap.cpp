#include "strata/mapping/heightmap.h"

#include <limits>

namespace strata::mapping {

Heightmap ExtractTopSurface(const TsdfVolume& volume, float min_weight) {
  Heightmap h;
  h.cell_m = volume.config().voxel_m;
  const auto sdf = volume.sdf();
  const auto weight = volume.weight();
  const openvdb::CoordBBox bbox = sdf->evalActiveVoxelBoundingBox();
  if (bbox.empty()) return h;
  h.i0 = bbox.min().x();
  h.j0 = bbox.min().y();
  h.nx = bbox.max().x() - h.i0 + 1;
  h.ny = bbox.max().y() - h.j0 + 1;
  const float nan = std::numeric_limits<float>::quiet_NaN();
  h.z_m.assign(static_cast<size_t>(h.nx) * h.ny, nan);
  h.weight.assign(h.z_m.size(), 0.0f);
  auto sdf_acc = sdf->getConstAccessor();
  auto w_acc = weight->getConstAccessor();
  // Every valid voxel in front of the surface whose lower neighbour is valid and behind.
  for (auto it = sdf->cbeginValueOn(); it; ++it) {
    const float d_up = *it;
    if (!(d_up > 0)) continue;
    const openvdb::Coord up = it.getCoord();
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
  return h;
}

}  // namespace strata::mapping
