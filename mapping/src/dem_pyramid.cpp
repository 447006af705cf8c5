#include "strata/mapping/dem_pyramid.h"

#include <tbb/parallel_for.h>

#include <algorithm>
#include <cmath>
#include <limits>
#include <stdexcept>

namespace strata::mapping {
namespace {

constexpr float kNaN = std::numeric_limits<float>::quiet_NaN();

Eigen::Vector2d MercatorToEnu(const SiteFrame& frame, double x, double y) {
  double lon = 0, lat = 0;
  MercatorToLonLat(x, y, lon, lat);
  const Eigen::Vector3d p = frame.ToEnu({lat, lon, frame.origin().height_m});
  return p.head<2>();
}

}  // namespace

bool SampleSurface(const Heightmap& h, double x_m, double y_m, float& z_m, float& weight) {
  if (h.nx == 0) return false;
  // Fractional cell coordinates (cell centres at integers), in the map's cell indices
  // rather than the heightmap's, so that the weights do not depend on where the
  // heightmap starts (an update's surface covers less than a full build's).
  const double fi = x_m / h.cell_m, fj = y_m / h.cell_m;
  const double fli = std::floor(fi), flj = std::floor(fj);
  const double a = fi - fli, b = fj - flj;
  const int i = static_cast<int>(fli) - h.i0, j = static_cast<int>(flj) - h.j0;
  const double wts[4] = {(1 - a) * (1 - b), a * (1 - b), (1 - a) * b, a * b};
  const int di[4] = {0, 1, 0, 1}, dj[4] = {0, 0, 1, 1};
  double sz = 0, sw = 0, sc = 0;
  for (int k = 0; k < 4; ++k) {
    const int ii = i + di[k], jj = j + dj[k];
    if (!(wts[k] > 0) || ii < 0 || jj < 0 || ii >= h.nx || jj >= h.ny) continue;
    const size_t q = static_cast<size_t>(jj) * h.nx + ii;
    if (std::isnan(h.z_m[q])) continue;
    sz += wts[k] * h.z_m[q];
    sc += wts[k] * h.weight[q];
    sw += wts[k];
  }
  if (!(sw > 1e-6)) return false;
  z_m = static_cast<float>(sz / sw);
  weight = static_cast<float>(sc / sw);
  return true;
}

Heightmap ProductSurface(const TsdfVolume& volume, const DemOptions& config,
                         const openvdb::CoordBBox* region) {
  Heightmap h = ExtractTopSurface(volume, config.min_weight, region);
  DropIsolatedCells(h);
  FillSmallHoles(h);
  return h;
}

SiteTiling MakeSiteTiling(const SiteFrame& frame, double x0, double y0, double x1, double y1,
                          double voxel_m, int tile_px) {
  SiteTiling t;
  t.tile_px = tile_px;
  t.bounds = {INFINITY, INFINITY, -INFINITY, -INFINITY};
  for (double x : {x0, x1}) {
    for (double y : {y0, y1}) {
      const Geodetic g = frame.ToGeodetic({x, y, 0.0});
      double mx = 0, my = 0;
      LonLatToMercator(g.lon_deg, g.lat_deg, mx, my);
      t.bounds.x0 = std::min(t.bounds.x0, mx);
      t.bounds.y0 = std::min(t.bounds.y0, my);
      t.bounds.x1 = std::max(t.bounds.x1, mx);
      t.bounds.y1 = std::max(t.bounds.y1, my);
    }
  }
  t.native_zoom = NativeZoom(frame.origin().lat_deg, voxel_m, tile_px);
  t.min_zoom = OverviewZoom(t.bounds, t.native_zoom);
  return t;
}

SiteTiling TilingOfVolume(const TsdfVolume& volume, const SiteFrame& frame, int tile_px) {
  const openvdb::CoordBBox b = volume.sdf()->evalActiveVoxelBoundingBox();
  const double vs = volume.config().voxel_m;
  return MakeSiteTiling(frame, (b.min().x() - 0.5) * vs, (b.min().y() - 0.5) * vs,
                        (b.max().x() + 0.5) * vs, (b.max().y() + 0.5) * vs, vs, tile_px);
}

void PixelRect::Expand(int c, int r) {
  if (empty()) {
    *this = {c, r, c, r};
    return;
  }
  c0 = std::min(c0, c), r0 = std::min(r0, r), c1 = std::max(c1, c), r1 = std::max(r1, r);
}

void PixelRect::Expand(const PixelRect& o) {
  if (o.empty()) return;
  Expand(o.c0, o.r0);
  Expand(o.c1, o.r1);
}

namespace {

/// The pixels of `tile` whose sample's four cells meet `cells` (all of them without),
/// rendered from `h`.
PixelRect RenderPixels(const Heightmap& h, const SiteFrame& frame, const openvdb::CoordBBox* cells,
                       const DemOptions& config, DemTile& tile) {
  const int n = tile.size;
  PixelRect done;
  // The map-frame position of the tile's corners; inside a tile (tens of metres) the
  // mapping is affine to well under a millimetre, so pixel centres are interpolated.
  const MercatorRect b = TileBounds(tile.id);
  const Eigen::Vector2d nw = MercatorToEnu(frame, b.x0, b.y1);
  const Eigen::Vector2d ne = MercatorToEnu(frame, b.x1, b.y1);
  const Eigen::Vector2d sw = MercatorToEnu(frame, b.x0, b.y0);
  const Eigen::Vector2d se = MercatorToEnu(frame, b.x1, b.y0);
  if (cells && !(h.cell_m > 0)) return done;  // no cell size: no cells to touch
  const double cell = h.cell_m > 0 ? h.cell_m : 1.0;
  for (int r = 0; r < n; ++r) {
    const double v = (r + 0.5) / n;
    for (int c = 0; c < n; ++c) {
      const double u = (c + 0.5) / n;
      const Eigen::Vector2d p = (1 - v) * ((1 - u) * nw + u * ne) + v * ((1 - u) * sw + u * se);
      if (cells) {
        // The sample's cells are floor(p / cell) and the one after, on each axis.
        const double fi = std::floor(p.x() / cell), fj = std::floor(p.y() / cell);
        if (fi + 1 < cells->min().x() || fi > cells->max().x() || fj + 1 < cells->min().y() ||
            fj > cells->max().y())
          continue;
      }
      done.Expand(c, r);
      const size_t k = static_cast<size_t>(r) * n + c;
      float z = 0, w = 0;
      if (!SampleSurface(h, p.x(), p.y(), z, w)) {
        tile.z_m[k] = kNaN, tile.count[k] = 0, tile.sigma_m[k] = kNaN;
        continue;
      }
      tile.z_m[k] = z;
      tile.count[k] = w;
      tile.sigma_m[k] = static_cast<float>(config.sounding_sigma_m / std::sqrt(std::max(1.0f, w)));
    }
  }
  return done;
}

}  // namespace

DemTile RenderTile(const Heightmap& h, const SiteFrame& frame, const TileId& id,
                   const DemOptions& config) {
  DemTile tile = DemTile::Empty(id, config.tile_px);
  if (h.nx == 0) return tile;
  RenderPixels(h, frame, nullptr, config, tile);
  return tile;
}

PixelRect RenderTilePart(const Heightmap& h, const SiteFrame& frame,
                         const openvdb::CoordBBox& cells, const DemOptions& config, DemTile& tile) {
  return RenderPixels(h, frame, &cells, config, tile);
}

PixelRect DownsampleInto(const DemTile& child, int quadrant, const PixelRect& child_rect,
                         DemTile& parent) {
  const int n = parent.size;
  if (n < 2 || n % 2 || child.size != n)
    throw std::invalid_argument("DownsampleInto: tiles must be of one even size");
  PixelRect done;
  if (child_rect.empty()) return done;
  const int half = n / 2;
  const int oc = (quadrant & 1) ? half : 0, or_ = (quadrant & 2) ? half : 0;
  const int c0 = std::max(0, child_rect.c0) / 2, c1 = std::min(n - 1, child_rect.c1) / 2;
  const int r0 = std::max(0, child_rect.r0) / 2, r1 = std::min(n - 1, child_rect.r1) / 2;
  for (int r = r0; r <= r1; ++r) {
    for (int c = c0; c <= c1; ++c) {
      double sz = 0, ss = 0, sc = 0;
      int m = 0;
      for (int dr = 0; dr < 2; ++dr) {
        for (int dc = 0; dc < 2; ++dc) {
          const size_t k = static_cast<size_t>(2 * r + dr) * n + (2 * c + dc);
          if (std::isnan(child.z_m[k])) continue;
          sz += child.z_m[k];
          sc += child.count[k];
          ss += std::isnan(child.sigma_m[k]) ? 0.0 : double(child.sigma_m[k]) * child.sigma_m[k];
          ++m;
        }
      }
      const size_t k = static_cast<size_t>(or_ + r) * n + (oc + c);
      if (m == 0) {
        parent.z_m[k] = kNaN, parent.count[k] = 0, parent.sigma_m[k] = kNaN;
      } else {
        parent.z_m[k] = static_cast<float>(sz / m);
        parent.count[k] = static_cast<float>(sc);
        parent.sigma_m[k] = static_cast<float>(std::sqrt(ss) / m);
      }
    }
  }
  done = {oc + c0, or_ + r0, oc + c1, or_ + r1};
  return done;
}

DemTile Downsample(const TileId& parent, const DemTile* const children[4], int n) {
  if (n < 2 || n % 2) throw std::invalid_argument("Downsample: tile size must be even");
  DemTile out = DemTile::Empty(parent, n);
  for (int k = 0; k < 4; ++k)
    if (children[k]) DownsampleInto(*children[k], k, PixelRect::Whole(n), out);
  return out;
}

std::map<TileId, DemTile> BuildDemPyramid(const TsdfVolume& volume, const SiteFrame& frame,
                                          const SiteTiling& tiling, const DemOptions& config) {
  std::map<TileId, DemTile> out;
  const Heightmap h = ProductSurface(volume, config);
  const TileRange nat = tiling.RangeAt(tiling.native_zoom);
  std::vector<TileId> ids;
  for (int y = nat.y0; y <= nat.y1; ++y)
    for (int x = nat.x0; x <= nat.x1; ++x) ids.push_back({nat.z, x, y});
  std::vector<DemTile> tiles(ids.size());
  tbb::parallel_for(size_t{0}, ids.size(), [&](size_t i) {
    tiles[i] = RenderTile(h, frame, ids[i], config);
    QuantizeDemTile(tiles[i]);  // as the store's rows hold them
  });
  for (size_t i = 0; i < ids.size(); ++i) {
    if (tiles[i].AnyObserved()) out.emplace(ids[i], std::move(tiles[i]));
  }
  for (int z = tiling.native_zoom - 1; z >= tiling.min_zoom; --z) {
    const TileRange range = tiling.RangeAt(z);
    for (int y = range.y0; y <= range.y1; ++y) {
      for (int x = range.x0; x <= range.x1; ++x) {
        const DemTile* children[4];
        bool any = false;
        for (int k = 0; k < 4; ++k) {
          auto it = out.find({z + 1, 2 * x + (k & 1), 2 * y + (k >> 1)});
          children[k] = it == out.end() ? nullptr : &it->second;
          any = any || children[k];
        }
        if (!any) continue;
        DemTile t = Downsample({z, x, y}, children, config.tile_px);
        QuantizeDemTile(t);
        if (t.AnyObserved()) out.emplace(TileId{z, x, y}, std::move(t));
      }
    }
  }
  return out;
}

}  // namespace strata::mapping
