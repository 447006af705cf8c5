#include "strata/core/geographic_grid.h"

#include <algorithm>
#include <cmath>

namespace strata {
namespace {

double TileDegrees(int z) { return 180.0 / std::ldexp(1.0, z); }

int Clamp(double v, int n) {
  if (!(v >= 0)) return 0;  // also NaN
  return v >= n ? n - 1 : static_cast<int>(v);
}

}  // namespace

int GeoColumns(int z) { return 2 << z; }
int GeoRows(int z) { return 1 << z; }

bool IsValidGeoTile(const GeoTileId& t) {
  return t.z >= 0 && t.z <= kMaxGeoLevel && t.x >= 0 && t.x < GeoColumns(t.z) && t.y >= 0 &&
         t.y < GeoRows(t.z);
}

GeoRect GeoTileBounds(const GeoTileId& t) {
  const double w = TileDegrees(t.z);
  return {-180.0 + t.x * w, -90.0 + t.y * w, -180.0 + (t.x + 1) * w, -90.0 + (t.y + 1) * w};
}

GeoTileId GeoTileAt(double lon_deg, double lat_deg, int z) {
  const double w = TileDegrees(z);
  return {z, Clamp(std::floor((lon_deg + 180.0) / w), GeoColumns(z)),
          Clamp(std::floor((lat_deg + 90.0) / w), GeoRows(z))};
}

GeoTileRange GeoRangeOf(const GeoRect& r, int z) {
  const GeoTileId a = GeoTileAt(r.west, r.south, z), b = GeoTileAt(r.east, r.north, z);
  return {z, std::min(a.x, b.x), std::min(a.y, b.y), std::max(a.x, b.x), std::max(a.y, b.y)};
}

int FlipGeoRow(int z, int y) { return GeoRows(z) - 1 - y; }

}  // namespace strata
