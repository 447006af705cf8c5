/// @file geographic_grid.h
/// @brief The WGS84 geographic tile grid of Cesium terrain (EPSG:4326, the TMS profile
/// "global-geodetic" of quantized-mesh 1.0 and CesiumJS's GeographicTilingScheme).
///
/// Level z has 2^(z+1) columns and 2^z rows of square tiles of 180 / 2^z degrees:
/// level 0 is two tiles, the western and the eastern hemisphere. Column x runs east from
/// longitude -180; row y runs north from latitude -90 (TMS: y = 0 is the southernmost
/// row, as quantized-mesh's `layer.json` has `"scheme": "tms"`). Longitudes and latitudes
/// are geodetic degrees on WGS84; no projection is involved, so a tile's bounds are exact.
#pragma once

#include <compare>
#include <cstdint>

namespace strata {

/// Deepest level of the grid (2^(z+1) columns must fit an int).
inline constexpr int kMaxGeoLevel = 29;

/// A tile of the geographic grid: level, column from the west, row from the south.
struct GeoTileId {
  int z = 0, x = 0, y = 0;
  bool operator==(const GeoTileId&) const = default;
  auto operator<=>(const GeoTileId&) const = default;
};

/// A rectangle in geodetic degrees, west < east, south < north (no antimeridian crossing).
struct GeoRect {
  double west = 0, south = 0, east = 0, north = 0;
};

/// The tiles of level z that a rectangle touches: x0..x1, y0..y1 inclusive (rows from
/// the south).
struct GeoTileRange {
  int z = 0, x0 = 0, y0 = 0, x1 = -1, y1 = -1;
  bool Contains(const GeoTileId& t) const {
    return t.z == z && t.x >= x0 && t.x <= x1 && t.y >= y0 && t.y <= y1;
  }
  int64_t count() const { return int64_t{x1 - x0 + 1} * (y1 - y0 + 1); }
};

/// Columns and rows of level z: 2^(z+1) and 2^z.
int GeoColumns(int z);
int GeoRows(int z);
/// Whether 0 <= z <= kMaxGeoLevel, 0 <= x < 2^(z+1), 0 <= y < 2^z.
bool IsValidGeoTile(const GeoTileId& t);
/// The tile's bounds, degrees.
GeoRect GeoTileBounds(const GeoTileId& t);
/// The tile of level z containing a point (longitude and latitude clamped to the grid;
/// a point on an edge belongs to the tile east or north of it, except at 180 and 90).
GeoTileId GeoTileAt(double lon_deg, double lat_deg, int z);
/// The tiles of level z a rectangle touches (closed rectangle, clamped to the grid).
GeoTileRange GeoRangeOf(const GeoRect& r, int z);
/// The row counted from the north instead (CesiumJS's "slippyMap" scheme), and back.
int FlipGeoRow(int z, int y);

}  // namespace strata
