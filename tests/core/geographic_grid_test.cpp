// The geographic grid against the figures of the quantized-mesh and Cesium conventions.
#include "strata/core/geographic_grid.h"

#include <gtest/gtest.h>

namespace strata {
namespace {

TEST(GeographicGrid, LevelZeroIsTheTwoHemispheres) {
  // quantized-mesh 1.0: "the root tiles are 0/0/0 (western hemisphere) and 0/1/0".
  EXPECT_EQ(GeoColumns(0), 2);
  EXPECT_EQ(GeoRows(0), 1);
  const GeoRect w = GeoTileBounds({0, 0, 0}), e = GeoTileBounds({0, 1, 0});
  EXPECT_DOUBLE_EQ(w.west, -180);
  EXPECT_DOUBLE_EQ(w.east, 0);
  EXPECT_DOUBLE_EQ(w.south, -90);
  EXPECT_DOUBLE_EQ(w.north, 90);
  EXPECT_DOUBLE_EQ(e.west, 0);
  EXPECT_DOUBLE_EQ(e.east, 180);
  EXPECT_FALSE(IsValidGeoTile({0, 2, 0}));
  EXPECT_FALSE(IsValidGeoTile({0, 0, 1}));
  EXPECT_TRUE(IsValidGeoTile({kMaxGeoLevel, GeoColumns(kMaxGeoLevel) - 1, 0}));
  EXPECT_FALSE(IsValidGeoTile({kMaxGeoLevel + 1, 0, 0}));
}

TEST(GeographicGrid, RowsRunNorthFromTheSouthPole) {
  // Level 1: 4 x 2 tiles of 90 degrees; row 0 is the southern one (TMS).
  const GeoTileId lisbon = GeoTileAt(-9.14, 38.72, 1);
  EXPECT_EQ(lisbon, (GeoTileId{1, 1, 1}));
  const GeoRect b = GeoTileBounds(lisbon);
  EXPECT_DOUBLE_EQ(b.west, -90);
  EXPECT_DOUBLE_EQ(b.east, 0);
  EXPECT_DOUBLE_EQ(b.south, 0);
  EXPECT_DOUBLE_EQ(b.north, 90);
  EXPECT_EQ(FlipGeoRow(1, 1), 0);  // the slippy-map row of the same tile
  EXPECT_EQ(FlipGeoRow(1, FlipGeoRow(1, 0)), 0);
  // Level 16 of a site in Portugal: a tile is 180 / 65536 degrees.
  const GeoTileId t = GeoTileAt(-8.1, 40.7, 16);
  const GeoRect r = GeoTileBounds(t);
  EXPECT_LE(r.west, -8.1);
  EXPECT_GT(r.east, -8.1);
  EXPECT_LE(r.south, 40.7);
  EXPECT_GT(r.north, 40.7);
  EXPECT_NEAR(r.east - r.west, 180.0 / 65536, 1e-15);
  EXPECT_EQ(t.x, static_cast<int>((-8.1 + 180) / (180.0 / 65536)));
  EXPECT_EQ(t.y, static_cast<int>((40.7 + 90) / (180.0 / 65536)));
}

TEST(GeographicGrid, EdgesAndRangesAreClamped) {
  EXPECT_EQ(GeoTileAt(180, 90, 3), (GeoTileId{3, 15, 7}));
  EXPECT_EQ(GeoTileAt(-180, -90, 3), (GeoTileId{3, 0, 0}));
  EXPECT_EQ(GeoTileAt(400, -400, 2), (GeoTileId{2, 7, 0}));
  EXPECT_EQ(GeoTileAt(0, 0, 2), (GeoTileId{2, 4, 2}));  // on an edge: the tile east and north
  const GeoTileRange all = GeoRangeOf({-180, -90, 180, 90}, 2);
  EXPECT_EQ(all.count(), 8 * 4);
  const GeoTileRange one = GeoRangeOf({-8.2, 40.6, -8.0, 40.8}, 4);
  EXPECT_EQ(one.count(), 1);
  EXPECT_TRUE(one.Contains(GeoTileAt(-8.1, 40.7, 4)));
  EXPECT_FALSE(one.Contains(GeoTileAt(-8.1, 40.7, 5)));
}

}  // namespace
}  // namespace strata
