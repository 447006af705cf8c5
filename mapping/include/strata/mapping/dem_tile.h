/// @file dem_tile.h
/// @brief DEM tiles (DESIGN.md section 7): the cells of one WebMercatorQuad tile and their
/// encodings (Terrarium PNG, Mapbox Terrain-RGB PNG, float32 GeoTIFF, raw float32).
#pragma once

#include <cstdint>
#include <string>
#include <vector>

#include "strata/core/tiles.h"
#include "strata/result.h"

namespace strata::mapping {

/// One DEM tile: size x size cells, row-major from the north-west corner (row 0 is the
/// northern edge, as in the XYZ scheme), cell centres at the pixel centres of the tile.
struct DemTile {
  TileId id;
  int size = 256;
  std::vector<float> z_m;      ///< elevation above the site datum, m; NaN = unobserved
  std::vector<float> count;    ///< observation count (TSDF weight at the surface); 0 = none
  std::vector<float> sigma_m;  ///< vertical uncertainty (1 sigma), m; NaN = unobserved
  /// A tile of `size` with every cell unobserved (z and sigma NaN, count 0).
  /// @throw std::invalid_argument if size <= 0.
  static DemTile Empty(TileId id, int size = 256);
  /// Whether any elevation is not NaN.
  bool AnyObserved() const;
};

enum class DemEncoding { kTerrarium, kMapbox };

/// Terrarium (Mapzen / AWS terrain tiles): h = (R * 256 + G + B / 256) - 32768; encoded
/// with rounding to the nearest 1/256 m; heights clamped to the representable range
/// [-32768, 32767.99609375]; NaN is encoded as 0 m.
void TerrariumEncode(double h_m, uint8_t rgb[3]);
double TerrariumDecode(const uint8_t rgb[3]);
/// Mapbox Terrain-RGB v1: h = -10000 + (R * 65536 + G * 256 + B) * 0.1; encoded with
/// rounding to the nearest 0.1 m; clamped to [-10000, 1667721.5]; NaN is encoded as 0 m.
void MapboxEncode(double h_m, uint8_t rgb[3]);
double MapboxDecode(const uint8_t rgb[3]);

/// Fills NaN cells of a size x size grid from their observed neighbours (nearest
/// observed value, spreading outward), so that PNG encodings (no nodata) show no cliffs.
/// Nearest is by 8-neighbour steps (Chebyshev distance), ties broken deterministically.
/// All-NaN grids are left as they are. @throw std::invalid_argument if z is not size x size.
void FillFromNeighbours(std::vector<float>& z, int size);

/// RGB PNG (8 bit, no alpha) of the tile's elevation in `encoding`, unobserved cells
/// filled from their neighbours (all-unobserved: height 0). Errors: kInvalidArgument (size
/// <= 0 or z_m not size x size), kInternal (GDAL).
Result<std::string> EncodeDemPng(const DemTile& tile, DemEncoding encoding);
/// A PNG of 8-bit pixels, interleaved (RGB with 3 bands, RGBA with 4), rows from the top.
/// Errors: kInvalidArgument (sizes), kInternal (GDAL).
Result<std::string> EncodePng(const std::vector<uint8_t>& pixels, int width, int height, int bands);
/// GeoTIFF of the tile in EPSG:3857 with its geotransform: band 1 elevation, band 2 count,
/// band 3 uncertainty, float32, deflate. NaN elevations and sigmas are written as -9999, the
/// dataset's nodata value; the count band holds 0 where unobserved (a GeoTIFF has one nodata
/// value for all bands, so GDAL reports -9999 as band 2's nodata too, and it never occurs
/// there). Errors: kInvalidArgument (invalid tile id, size <= 0 or grids not size x size),
/// kInternal (GDAL).
Result<std::string> EncodeDemGeoTiff(const DemTile& tile);
/// Raw little-endian float32 elevations, size * size values, NaN where unobserved.
/// @throw std::invalid_argument if z_m is not size x size.
std::string EncodeDemF32(const DemTile& tile);

/// A rectangle of a tile's pixels (columns c0..c1, rows r0..r1, inclusive), as an update
/// re-makes them; empty when c0 > c1.
struct PixelRect {
  int c0 = 0, r0 = 0, c1 = -1, r1 = -1;
  bool empty() const { return c0 > c1 || r0 > r1; }
  void Expand(int c, int r);
  void Expand(const PixelRect& o);
  static PixelRect Whole(int n) { return {0, 0, n - 1, n - 1}; }
  bool operator==(const PixelRect&) const = default;
};

/// The precision of the store's DEM rows, far below a sounding's (5 cm) and Terrarium's
/// step (3.9 mm): elevation to 1 mm, uncertainty to 0.01 mm, count to 1/256. Rounds an
/// observed cell's values to it, in place; exact to the float below 8 km of height
/// (beyond, a value may move by one step on a second call). The pyramid rounds every tile
/// it makes, so that a tile built from the store's rows equals one built from floats.
void QuantizeDemTile(DemTile& tile);
/// The same over the pixels of `rect` only.
void QuantizeDemTile(DemTile& tile, const PixelRect& rect);

/// The store's row format of a DEM tile (layer "dem"): "SDT2", the size as a 4-byte
/// little-endian integer, a coverage bitmap (bit i of byte i / 8: cell i observed, rows
/// from the north), then for the grids z_m, count and sigma_m in turn, over the observed
/// cells in raster order, each value in QuantizeDemTile's steps minus its prediction
/// (left + up - up-left where all three are observed, else left, else up, else the previous
/// observed value), zigzag-varint coded: 3.2 bytes a cell for a whole bejanca tile (212 kB,
/// BENCHMARKS.md), a quarter of the float grids, in about a millisecond. A tile that does not fit
/// (an unobserved cell with a count or a sigma, an observed one without, a value out of range) is
/// kept exactly as "SDT1": the three grids as little-endian float32 byte planes, deflated, as
/// stores before SDT2 hold them. Deterministic: the same tile, the same bytes; a
/// quantized tile round-trips bit for bit.
/// @throw std::invalid_argument if the grids are not size x size (size 1..4096).
std::string PackDemTile(const DemTile& tile);
/// The tile back from PackDemTile's bytes (SDT2 or SDT1). Errors: kCorrupt (magic, size,
/// truncated or trailing bytes, values out of range, zlib), naming the grid and cell.
Result<DemTile> UnpackDemTile(const TileId& id, const std::string& bytes);

}  // namespace strata::mapping
