// The DEM pyramid against an analytic surface: a flat floor gives flat tiles at its
// height at every zoom, whole over the observed area.
#include "strata/mapping/dem_pyramid.h"

#include <gtest/gtest.h>

#include <cmath>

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

}  // namespace
}  // namespace strata::mapping
