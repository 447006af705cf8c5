#include "strata/mapping/diff_products.h"

#include <algorithm>
#include <cmath>
#include <set>

#include "strata/mapping/dem_pyramid.h"

namespace strata::mapping {
namespace {

/// The tiles of the "dem" layer at zoom `z` that the versions after the lower of `from`
/// and `to`, up to the higher, wrote; sorted.
Result<std::vector<TileId>> ChangedDemTiles(const Store& store, int64_t from, int64_t to, int z) {
  std::set<TileId> changed;
  for (int64_t v = std::min(from, to) + 1; v <= std::max(from, to); ++v) {
    auto rows = store.TilesOfVersion(v, false);
    if (!rows) return rows.error();
    for (const auto& row : *rows)
      if (row.row.layer == "dem" && row.row.id.z == z) changed.insert(row.row.id);
  }
  return std::vector<TileId>(changed.begin(), changed.end());
}

}  // namespace

Result<VolumeReport> DiffVolumes(const Store& store, int64_t from, int64_t to,
                                 const VolumeOptions& options) {
  Heightmap h[2];
  const int64_t ids[2] = {from, to};
  for (int k = 0; k < 2; ++k) {
    TsdfVolume volume(store.site().tsdf);
    if (auto ok = store.Reconstruct(ids[k], volume); !ok) return ok.error();
    h[k] = ProductSurface(volume);
  }
  return ComputeVolumes(h[0], h[1], options);
}

Result<DiffReport> DiffVersions(const Store& store, int64_t from, int64_t to, int native_zoom) {
  DiffReport r;
  r.from = from;
  r.to = to;
  auto volumes = DiffVolumes(store, from, to);
  if (!volumes) return volumes.error();
  r.volumes = *volumes;
  auto changed = ChangedDemTiles(store, from, to, native_zoom);
  if (!changed) return changed.error();
  r.changed_native = std::move(*changed);
  return r;
}

Result<std::string> EncodeDiffTile(const TileId& id, const DemTile* from, const DemTile* to,
                                   DiffFormat format) {
  const int n = from ? from->size : to ? to->size : 256;
  std::vector<float> dz(static_cast<size_t>(n) * n, NAN);
  if (from && to && from->size == to->size) {
    for (size_t k = 0; k < dz.size(); ++k) dz[k] = to->z_m[k] - from->z_m[k];
  }
  if (format == DiffFormat::kF32) {
    DemTile t = DemTile::Empty(id, n);
    t.z_m = dz;
    return EncodeDemF32(t);
  }
  std::vector<uint8_t> rgba(dz.size() * 4);
  for (size_t k = 0; k < dz.size(); ++k) DiffColour(dz[k], 2.0, &rgba[4 * k]);
  return EncodePng(rgba, n, n, 4);
}

void DiffColour(float change_m, double scale_m, uint8_t rgba[4]) {
  if (std::isnan(change_m) || std::abs(change_m) < 0.05) {
    rgba[0] = rgba[1] = rgba[2] = rgba[3] = 0;
    return;
  }
  const double a = std::min(1.0, std::abs(change_m) / scale_m);
  // Light (255, 220, 220) to dark (160, 0, 0) red for cut; the same ramp in blue for fill.
  const auto mix = [&](double light, double dark) {
    return static_cast<uint8_t>(std::lround(light + (dark - light) * a));
  };
  const uint8_t strong = mix(255, 160), weak = mix(220, 0);
  if (change_m < 0) {
    rgba[0] = strong, rgba[1] = weak, rgba[2] = weak;
  } else {
    rgba[0] = weak, rgba[1] = weak, rgba[2] = strong;
  }
  rgba[3] = 255;
}

}  // namespace strata::mapping
