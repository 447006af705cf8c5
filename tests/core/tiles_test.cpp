// WebMercatorQuad tile math against published values (OGC 17-083r4 Annex D.1, the OSM
// slippy-map formulas) and round trips.
#include "strata/core/tiles.h"

#include <gtest/gtest.h>

#include <cmath>

namespace strata::mapping {
namespace {

constexpr double kHalf = 20037508.342789244;  // pi * 6378137

// The OSM wiki's tile numbers, computed the independent way (from lon/lat).
TileId Slippy(double lon, double lat, int z) {
  const double n = std::ldexp(1.0, z), r = lat * M_PI / 180;
  return {z, static_cast<int>(std::floor((lon + 180) / 360 * n)),
          static_cast<int>(std::floor((1 - std::asinh(std::tan(r)) / M_PI) / 2 * n))};
}

TEST(Tiles, MatrixSetMatchesTheOgcTable) {
  const MercatorRect w = TileBounds({0, 0, 0});
  EXPECT_DOUBLE_EQ(w.x0, -kHalf);
  EXPECT_DOUBLE_EQ(w.x1, kHalf);
  EXPECT_DOUBLE_EQ(w.y0, -kHalf);
  EXPECT_DOUBLE_EQ(w.y1, kHalf);
  // Cell sizes of 256-pixel tiles (OGC 17-083r4 Table D.1): z0 156543.0339280410 m,
  // z21 0.0746455354 m.
  EXPECT_NEAR((w.x1 - w.x0) / 256, 156543.0339280410, 1e-9);
  const MercatorRect t = TileBounds({21, 0, 0});
  EXPECT_NEAR((t.x1 - t.x0) / 256, 0.0746455354, 1e-10);
  // Tile (1, 0, 0) is the north-west quarter.
  const MercatorRect q = TileBounds({1, 0, 0});
  EXPECT_DOUBLE_EQ(q.x0, -kHalf);
  EXPECT_DOUBLE_EQ(q.x1, 0.0);
  EXPECT_DOUBLE_EQ(q.y0, 0.0);
  EXPECT_DOUBLE_EQ(q.y1, kHalf);
}

TEST(Tiles, LonLatRoundTripsAndMatchesTheSlippyFormulas) {
  double x = 0, y = 0;
  LonLatToMercator(180, 85.05112877980659, x, y);
  EXPECT_NEAR(x, kHalf, 1e-6);
  EXPECT_NEAR(y, kHalf, 1e-3);
  for (double lon : {-179.9, -8.1, 0.0, 13.4105, 151.2}) {
    for (double lat : {-60.0, -33.86, 0.0, 40.7, 52.52, 78.0}) {
      LonLatToMercator(lon, lat, x, y);
      double lon2 = 0, lat2 = 0;
      MercatorToLonLat(x, y, lon2, lat2);
      EXPECT_NEAR(lon2, lon, 1e-9);
      EXPECT_NEAR(lat2, lat, 1e-9);
      for (int z : {0, 1, 7, 15, 21, 25}) {
        EXPECT_EQ(TileAt(x, y, z), Slippy(lon, lat, z)) << lon << " " << lat << " z" << z;
      }
    }
  }
}

TEST(Tiles, PixelsRoundTripWithinATile) {
  const TileId t{21, 1000123, 777777};
  const MercatorRect b = TileBounds(t);
  double px = 0, py = 0;
  MercatorToPixel(t, 256, b.x0, b.y1, px, py);  // north-west corner
  EXPECT_NEAR(px, 0, 1e-6);
  EXPECT_NEAR(py, 0, 1e-6);
  MercatorToPixel(t, 256, b.x1, b.y0, px, py);  // south-east corner
  EXPECT_NEAR(px, 256, 1e-6);
  EXPECT_NEAR(py, 256, 1e-6);
  double x = 0, y = 0;
  PixelToMercator(t, 256, 10.5, 200.25, x, y);
  MercatorToPixel(t, 256, x, y, px, py);
  EXPECT_NEAR(px, 10.5, 1e-6);
  EXPECT_NEAR(py, 200.25, 1e-6);
}

TEST(Tiles, RangesZoomsAndParsing) {
  // A rectangle exactly on tile edges covers only those tiles.
  const MercatorRect b = TileBounds({5, 3, 7});
  const TileRange r = RangeOf(b, 5);
  EXPECT_EQ(r.x0, 3);
  EXPECT_EQ(r.x1, 3);
  EXPECT_EQ(r.y0, 7);
  EXPECT_EQ(r.y1, 7);
  EXPECT_EQ(RangeOf(b, 6).count(), 4);
  EXPECT_EQ(OverviewZoom(b, 12), 5);
  // At 40.7 N, 0.10 m voxels: z21 cells are 0.0566 m on the ground, z20 0.113 m.
  EXPECT_EQ(NativeZoom(40.7, 0.10), 21);
  EXPECT_EQ(NativeZoom(0.0, 0.15), 20);
  EXPECT_EQ(ParseTileId("21/123/456"), (TileId{21, 123, 456}));
  for (const char* bad : {"", "1/2/0", "-1/0/0", "3/1/1/", "3/1", "3//1", "a/1/1", " 3/1/1",
                          "31/0/0", "99999999999999/0/0", "3/+1/1", "3/1/1x"}) {
    EXPECT_FALSE(ParseTileId(bad).has_value()) << bad;
  }
  EXPECT_FALSE(IsValidTile({3, 8, 0}));
  EXPECT_TRUE(IsValidTile({3, 7, 7}));
}

}  // namespace
}  // namespace strata::mapping
