#include "strata/core/tiles.h"

#include <algorithm>
#include <charconv>
#include <cmath>

namespace strata {
namespace {

constexpr double kR = 6378137.0;
constexpr double kHalf = M_PI * kR;  // 20037508.342789244
constexpr double kMaxLat = 85.05112877980659;

double Width(int z) { return 2 * kHalf / std::ldexp(1.0, z); }

}  // namespace

std::string TileId::ToString() const {
  return std::to_string(z) + "/" + std::to_string(x) + "/" + std::to_string(y);
}

bool IsValidTile(const TileId& t) {
  if (t.z < 0 || t.z > kMaxZoom) return false;
  const int64_t n = int64_t{1} << t.z;
  return t.x >= 0 && t.y >= 0 && t.x < n && t.y < n;
}

void LonLatToMercator(double lon, double lat, double& x, double& y) {
  lat = std::clamp(lat, -kMaxLat, kMaxLat);
  x = kR * lon * M_PI / 180;
  y = kR * std::log(std::tan(M_PI / 4 + lat * M_PI / 360));
}

void MercatorToLonLat(double x, double y, double& lon, double& lat) {
  lon = x / kR * 180 / M_PI;
  lat = (2 * std::atan(std::exp(y / kR)) - M_PI / 2) * 180 / M_PI;
}

MercatorRect TileBounds(const TileId& t) {
  const double w = Width(t.z);
  return {-kHalf + t.x * w, kHalf - (t.y + 1) * w, -kHalf + (t.x + 1) * w, kHalf - t.y * w};
}

TileId TileAt(double x, double y, int z) {
  const double w = Width(z);
  const int64_t n = int64_t{1} << z;
  const auto clampi = [n](double v) {
    return static_cast<int>(std::clamp<int64_t>(static_cast<int64_t>(std::floor(v)), 0, n - 1));
  };
  return {z, clampi((x + kHalf) / w), clampi((kHalf - y) / w)};
}

void MercatorToPixel(const TileId& t, int size, double x, double y, double& px, double& py) {
  const MercatorRect b = TileBounds(t);
  const double s = size / (b.x1 - b.x0);
  px = (x - b.x0) * s;
  py = (b.y1 - y) * s;
}

void PixelToMercator(const TileId& t, int size, double px, double py, double& x, double& y) {
  const MercatorRect b = TileBounds(t);
  const double s = (b.x1 - b.x0) / size;
  x = b.x0 + px * s;
  y = b.y1 - py * s;
}

TileRange RangeOf(const MercatorRect& r, int z) {
  const TileId a = TileAt(r.x0, r.y1, z);  // north-west
  // The south-east corner, nudged inside so that a rectangle ending on a tile edge does
  // not reach into the next tile.
  const double e = Width(z) * 1e-9;
  const TileId b = TileAt(r.x1 - e, r.y0 + e, z);
  return {z, a.x, a.y, b.x, b.y};
}

double GroundScale(double lat_deg) { return std::cos(lat_deg * M_PI / 180); }

int NativeZoom(double lat_deg, double cell_m, int tile_px) {
  for (int z = 0; z <= kMaxZoom; ++z) {
    if (Width(z) / tile_px * GroundScale(lat_deg) <= cell_m) return z;
  }
  return kMaxZoom;
}

int OverviewZoom(const MercatorRect& r, int native) {
  for (int z = native; z > 0; --z) {
    if (RangeOf(r, z).count() == 1) return z;
  }
  return 0;
}

std::optional<TileId> ParseTileId(const std::string& s) {
  TileId t;
  const char* p = s.data();
  const char* end = s.data() + s.size();
  int* fields[3] = {&t.z, &t.x, &t.y};
  for (int i = 0; i < 3; ++i) {
    if (p == end || *p < '0' || *p > '9') return std::nullopt;
    auto [q, ec] = std::from_chars(p, end, *fields[i]);
    if (ec != std::errc()) return std::nullopt;
    p = q;
    if (i < 2) {
      if (p == end || *p != '/') return std::nullopt;
      ++p;
    }
  }
  if (p != end || !IsValidTile(t)) return std::nullopt;
  return t;
}

}  // namespace strata
