// The DEM pyramid against an analytic surface: a flat floor gives flat tiles at its
// height at every zoom, whole over the observed area.
#include "strata/mapping/dem_pyramid.h"

#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <cstring>

namespace strata::mapping {
namespace {

TEST(DemPyramid, FlatFloorGivesAFlatDemAtEveryZoom) {
  // A floor at z = -5.3 m over [-20, 20] x [-15, 15], seen three times from 5 m above.
  TsdfVolume v;
  std::vector<Eigen::Vector3f> pts;
  for (double x = -20; x <= 20; x += 0.05)
    for (double y = -15; y <= 15; y += 0.05) pts.emplace_back(x, y, -5.3f);
  for (int pass = 0; pass < 4; ++pass) {
    // Origins above the floor, every 2 m (rays from one origin only would be oblique).
    std::vector<std::vector<Eigen::Vector3f>> groups(21 * 16);
    std::vector<ScanView> views;
    for (const auto& p : pts) {
      const int gx = static_cast<int>(std::lround((p.x() + 20) / 2));
      const int gy = static_cast<int>(std::lround((p.y() + 15) / 2));
      groups[gx * 16 + gy].push_back(p);
    }
    for (int gx = 0; gx < 21; ++gx)
      for (int gy = 0; gy < 16; ++gy)
        views.push_back(
            {Eigen::Vector3d(gx * 2.0 - 20, gy * 2.0 - 15, -0.3), &groups[gx * 16 + gy], 1.0f});
    v.IntegrateRays(views);
  }
  const SiteFrame frame({40.7, -8.1, 52.0});
  const SiteTiling tiling = MakeSiteTiling(frame, -20, -15, 20, 15, 0.10);
  EXPECT_EQ(tiling.native_zoom, 21);
  EXPECT_EQ(tiling.RangeAt(tiling.min_zoom).count(), 1);
  const auto tiles = BuildDemPyramid(v, frame, tiling);
  ASSERT_FALSE(tiles.empty());
  int zooms_seen = 0;
  for (int z = tiling.min_zoom; z <= tiling.native_zoom; ++z) {
    int observed = 0;
    double sq = 0;
    for (const auto& [id, t] : tiles) {
      if (id.z != z) continue;
      EXPECT_TRUE(tiling.RangeAt(z).Contains(id)) << id.ToString();
      for (size_t k = 0; k < t.z_m.size(); ++k) {
        if (std::isnan(t.z_m[k])) continue;
        ++observed;
        // Oblique rays put the zero crossing a fraction of a voxel off in places.
        EXPECT_NEAR(t.z_m[k], -5.3, 0.02) << id.ToString() << " cell " << k;
        sq += (t.z_m[k] + 5.3) * (t.z_m[k] + 5.3);
        EXPECT_GT(t.count[k], 0);
        EXPECT_GT(t.sigma_m[k], 0);
      }
    }
    // The observed area, 40 m x 30 m, in cells of this zoom (ground size at 40.7 N).
    const MercatorRect b = TileBounds({z, 0, 0});
    const double cell = (b.x1 - b.x0) / 256 * GroundScale(40.7);
    const double expected = 40 * 30 / (cell * cell);
    EXPECT_NEAR(observed, expected, 0.08 * expected + 8) << "z" << z;
    EXPECT_LT(std::sqrt(sq / observed), 0.005) << "z" << z;
    ++zooms_seen;
  }
  EXPECT_EQ(zooms_seen, tiling.native_zoom - tiling.min_zoom + 1);
}

TEST(DemPyramid, DownsampleAveragesChildren) {
  DemTile a = DemTile::Empty({3, 0, 0}, 4), b = DemTile::Empty({3, 1, 0}, 4);
  for (size_t k = 0; k < 16; ++k) {
    a.z_m[k] = 1.0f, a.count[k] = 2, a.sigma_m[k] = 0.1f;
    b.z_m[k] = static_cast<float>(k % 4);  // columns 0..3
    b.count[k] = 1, b.sigma_m[k] = 0.1f;
  }
  b.z_m[0] = NAN;  // one unobserved child cell
  const DemTile* children[4] = {&a, &b, nullptr, nullptr};
  const DemTile p = Downsample({2, 0, 0}, children, 4);
  EXPECT_FLOAT_EQ(p.z_m[0], 1.0f);                // from a
  EXPECT_FLOAT_EQ(p.count[0], 8.0f);              // 4 children cells x 2
  EXPECT_FLOAT_EQ(p.z_m[2], (1 + 0 + 1) / 3.0f);  // b's cells (0,0) NaN, (1,0), (0,1), (1,1)
  EXPECT_FLOAT_EQ(p.z_m[3], 2.5f);
  EXPECT_TRUE(std::isnan(p.z_m[8]));      // south half: no children
  EXPECT_NEAR(p.sigma_m[0], 0.05, 1e-6);  // sigma of a mean of 4
}

bool SameBits(float a, float b) { return std::memcmp(&a, &b, 4) == 0; }

TEST(DemPyramid, RePaintingTheChangedCellsOfATileEqualsRenderingItWhole) {
  // A wavy floor over [-12, 12]^2 at 40.7 N (native zoom 21: a tile is about 14 m).
  TsdfVolume v;
  std::vector<Eigen::Vector3f> pts;
  for (double x = -12; x <= 12; x += 0.05)
    for (double y = -12; y <= 12; y += 0.05)
      pts.emplace_back(x, y, static_cast<float>(-5 + 0.3 * std::sin(0.5 * x) * std::cos(0.4 * y)));
  std::vector<std::vector<Eigen::Vector3f>> groups(13 * 13);
  for (const auto& p : pts)
    groups[std::lround((p.x() + 12) / 2) * 13 + std::lround((p.y() + 12) / 2)].push_back(p);
  std::vector<ScanView> views;
  for (int gx = 0; gx < 13; ++gx)
    for (int gy = 0; gy < 13; ++gy)
      views.push_back(
          {Eigen::Vector3d(gx * 2.0 - 12, gy * 2.0 - 12, 0), &groups[gx * 13 + gy], 1.0f});
  v.IntegrateRays(views);
  v.IntegrateRays(views);
  const SiteFrame frame({40.7, -8.1, 0.0});
  const DemOptions config;
  const Heightmap whole_h = ProductSurface(v, config);
  double mx = 0, my = 0;
  LonLatToMercator(-8.1, 40.7, mx, my);
  const TileId id = TileAt(mx, my, 21);
  const DemTile whole = RenderTile(whole_h, frame, id, config);
  ASSERT_TRUE(whole.AnyObserved());

  // The cells an update changed (2 m x 3 m near the origin), the surface over them plus a
  // margin of 6 cells, as UpdateProducts does.
  const openvdb::CoordBBox changed(openvdb::Coord(-10, -5, 0), openvdb::Coord(10, 25, 0));
  const openvdb::CoordBBox around(openvdb::Coord(-16, -11, 0), openvdb::Coord(16, 31, 0));
  const Heightmap part_h = ProductSurface(v, config, &around);
  DemTile stale = DemTile::Empty(id, 256);
  std::fill(stale.z_m.begin(), stale.z_m.end(), 99.0f);
  const PixelRect dirty = RenderTilePart(part_h, frame, changed, config, stale);
  ASSERT_FALSE(dirty.empty());
  int remade = 0, kept = 0;
  for (int r = 0; r < 256; ++r) {
    for (int c = 0; c < 256; ++c) {
      const size_t k = static_cast<size_t>(r) * 256 + c;
      const bool in_rect = c >= dirty.c0 && c <= dirty.c1 && r >= dirty.r0 && r <= dirty.r1;
      if (stale.z_m[k] == 99.0f) {
        ++kept;
        continue;
      }
      ++remade;
      EXPECT_TRUE(in_rect) << c << "," << r;
      EXPECT_TRUE(SameBits(stale.z_m[k], whole.z_m[k])) << c << "," << r;
      EXPECT_TRUE(SameBits(stale.count[k], whole.count[k])) << c << "," << r;
      EXPECT_TRUE(SameBits(stale.sigma_m[k], whole.sigma_m[k])) << c << "," << r;
    }
  }
  // About the changed 2.1 m x 3.1 m in cells of 6.3 cm at this latitude.
  EXPECT_GT(remade, 1200);
  EXPECT_GT(kept, 256 * 256 / 2);
  // And every pixel whose sample lies among the changed cells was re-made: its centre in
  // the map frame, from the tile's corners as RenderTile takes them.
  const MercatorRect tb = TileBounds(id);
  const auto enu = [&](double x, double y) {
    double lon = 0, lat = 0;
    MercatorToLonLat(x, y, lon, lat);
    return frame.ToEnu({lat, lon, 0.0});
  };
  const Eigen::Vector3d nw = enu(tb.x0, tb.y1), ne = enu(tb.x1, tb.y1);
  const Eigen::Vector3d sw = enu(tb.x0, tb.y0), se = enu(tb.x1, tb.y0);
  int inside = 0;
  for (int r = 0; r < 256; ++r) {
    for (int c = 0; c < 256; ++c) {
      const double u = (c + 0.5) / 256, w = (r + 0.5) / 256;
      const Eigen::Vector3d p = (1 - w) * ((1 - u) * nw + u * ne) + w * ((1 - u) * sw + u * se);
      const double fi = std::floor(p.x() / 0.1), fj = std::floor(p.y() / 0.1);
      if (fi < changed.min().x() || fi + 1 > changed.max().x() || fj < changed.min().y() ||
          fj + 1 > changed.max().y())
        continue;
      ++inside;
      EXPECT_NE(stale.z_m[static_cast<size_t>(r) * 256 + c], 99.0f) << c << "," << r;
    }
  }
  EXPECT_GT(inside, 1000);
}

TEST(DemPyramid, DownsampleIntoPatchesTheQuarterOfAChangedChild) {
  DemTile ch[4];
  for (int q = 0; q < 4; ++q) {
    ch[q] = DemTile::Empty({9, q & 1, q >> 1}, 8);
    for (size_t k = 0; k < 64; ++k) {
      if ((k + q) % 5 == 0) continue;
      ch[q].z_m[k] = static_cast<float>(q + 0.1 * k), ch[q].count[k] = 1 + q;
      ch[q].sigma_m[k] = 0.03f;
    }
  }
  const DemTile* all[4] = {&ch[0], &ch[1], &ch[2], &ch[3]};
  DemTile parent = Downsample({8, 0, 0}, all, 8);
  // Child 3 (south-east) changes in its columns 2..5, rows 1..2.
  const PixelRect rect{2, 1, 5, 2};
  for (int r = rect.r0; r <= rect.r1; ++r)
    for (int c = rect.c0; c <= rect.c1; ++c) ch[3].z_m[r * 8 + c] = -7.0f - c;
  const PixelRect done = DownsampleInto(ch[3], 3, rect, parent);
  EXPECT_EQ(done.c0, 4 + 1);
  EXPECT_EQ(done.c1, 4 + 2);
  EXPECT_EQ(done.r0, 4 + 0);
  EXPECT_EQ(done.r1, 4 + 1);
  const DemTile want = Downsample({8, 0, 0}, all, 8);
  for (size_t k = 0; k < 64; ++k) {
    EXPECT_TRUE(SameBits(parent.z_m[k], want.z_m[k])) << k;
    EXPECT_TRUE(SameBits(parent.count[k], want.count[k])) << k;
    EXPECT_TRUE(SameBits(parent.sigma_m[k], want.sigma_m[k])) << k;
  }
}

}  // namespace
}  // namespace strata::mapping
