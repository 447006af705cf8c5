/// @file tiles.h
/// @brief OGC WebMercatorQuad tile math (EPSG:3857, XYZ scheme: y from the north).
///
/// Tile matrix z has 2^z x 2^z tiles over the square [-pi R, pi R]^2 of spherical
/// Mercator metres (R = 6378137 m); tile (x, y) spans x from -pi R + x * w to
/// -pi R + (x + 1) * w and y from pi R - y * w down to pi R - (y + 1) * w, w = 2 pi R / 2^z
/// (OGC 17-083r4, Annex D.1). Latitudes are clamped to +-85.0511287798 deg.
#pragma once

#include <cstdint>
#include <optional>
#include <string>

namespace strata {

inline constexpr int kMaxZoom = 30;

struct TileId {
  int z = 0, x = 0, y = 0;
  bool operator==(const TileId&) const = default;
  auto operator<=>(const TileId&) const = default;
  /// "z/x/y".
  std::string ToString() const;
};

/// Whether 0 <= z <= kMaxZoom and 0 <= x, y < 2^z.
bool IsValidTile(const TileId& t);

/// A rectangle in EPSG:3857 metres, x0 < x1, y0 < y1.
struct MercatorRect {
  double x0 = 0, y0 = 0, x1 = 0, y1 = 0;
};

/// Longitude/latitude (degrees, WGS84 taken as the sphere) to EPSG:3857 metres.
void LonLatToMercator(double lon_deg, double lat_deg, double& x_m, double& y_m);
void MercatorToLonLat(double x_m, double y_m, double& lon_deg, double& lat_deg);

/// Bounds of a tile.
MercatorRect TileBounds(const TileId& t);
/// The tile of zoom z containing a point (clamped to the matrix).
TileId TileAt(double x_m, double y_m, int z);
/// Fractional pixel coordinates of a point in a tile of `size` pixels (0,0 = the tile's
/// north-west corner; pixel centres at +0.5).
void MercatorToPixel(const TileId& t, int size, double x_m, double y_m, double& px, double& py);
/// The point at fractional pixel coordinates of a tile.
void PixelToMercator(const TileId& t, int size, double px, double py, double& x_m, double& y_m);

/// The tiles of zoom z that a rectangle touches: x0..x1, y0..y1 inclusive.
struct TileRange {
  int z = 0, x0 = 0, y0 = 0, x1 = -1, y1 = -1;
  bool Contains(const TileId& t) const {
    return t.z == z && t.x >= x0 && t.x <= x1 && t.y >= y0 && t.y <= y1;
  }
  int64_t count() const { return int64_t{x1 - x0 + 1} * (y1 - y0 + 1); }
};
TileRange RangeOf(const MercatorRect& r, int z);

/// Ground size of a Mercator metre at a latitude: a Mercator length L is L cos(lat) m.
double GroundScale(double lat_deg);
/// The smallest zoom whose cells (tile_px per tile) are no larger than `cell_m` on the
/// ground at `lat_deg`.
int NativeZoom(double lat_deg, double cell_m, int tile_px = 256);
/// The largest zoom at which `r` fits in one tile (at most `native`).
int OverviewZoom(const MercatorRect& r, int native);

/// Parses "z/x/y" (decimal, no signs); nullopt for junk or an invalid tile.
std::optional<TileId> ParseTileId(const std::string& s);

}  // namespace strata
