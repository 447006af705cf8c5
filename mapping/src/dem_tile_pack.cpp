// A DEM tile's grids and the store's row formats of them (dem_tile.h PackDemTile): SDT2,
// quantized and predicted, which every tile the pipeline makes fits; SDT1, the three
// grids as float32 byte planes deflated, for any other tile (and read from stores written
// before SDT2). Needs only zlib, so the fuzz build compiles it alone (tests/fuzz).
#include <zlib.h>

#include <algorithm>
#include <bit>
#include <cmath>
#include <cstring>
#include <limits>
#include <optional>
#include <stdexcept>

#include "strata/mapping/dem_tile.h"

namespace strata::mapping {
namespace {

static_assert(std::endian::native == std::endian::little, "the row formats are little-endian");

constexpr char kMagic1[4] = {'S', 'D', 'T', '1'};
constexpr char kMagic2[4] = {'S', 'D', 'T', '2'};
constexpr int kMaxSize = 4096;
constexpr float kNaN = std::numeric_limits<float>::quiet_NaN();

/// Steps per unit of the three grids in SDT2 (z_m, count, sigma_m): 1 mm, 1/256, 0.01 mm.
constexpr double kSteps[3] = {1000.0, 256.0, 100000.0};
/// Quantized values beyond this are not SDT2 (kept as floats, SDT1): far past any height,
/// and within the int64 arithmetic of the predictor.
constexpr double kMaxSteps = 1e15;

void CheckGrids(const DemTile& t, const char* what) {
  const size_t cells = static_cast<size_t>(t.size) * t.size;
  if (t.size <= 0 || t.size > kMaxSize || t.z_m.size() != cells || t.count.size() != cells ||
      t.sigma_m.size() != cells)
    throw std::invalid_argument(std::string(what) + ": tile " + t.id.ToString() +
                                " grids are not size x size");
}

std::string Header(const char magic[4], int size) {
  std::string out(8, '\0');
  std::memcpy(out.data(), magic, 4);
  const uint32_t s = static_cast<uint32_t>(size);
  std::memcpy(out.data() + 4, &s, 4);
  return out;
}

std::string PackV1(const DemTile& t) {
  const size_t cells = static_cast<size_t>(t.size) * t.size;
  // Byte planes: plane b of grid g holds byte b of every value.
  std::string raw(3 * cells * 4, '\0');
  const std::vector<float>* grids[3] = {&t.z_m, &t.count, &t.sigma_m};
  for (int g = 0; g < 3; ++g) {
    const auto* src = reinterpret_cast<const uint8_t*>(grids[g]->data());
    char* dst = raw.data() + g * cells * 4;
    for (size_t i = 0; i < cells; ++i)
      for (int b = 0; b < 4; ++b) dst[b * cells + i] = static_cast<char>(src[4 * i + b]);
  }
  uLongf n = compressBound(raw.size());
  std::string out = Header(kMagic1, t.size);
  out.resize(8 + n);
  compress2(reinterpret_cast<Bytef*>(out.data() + 8), &n,
            reinterpret_cast<const Bytef*>(raw.data()), raw.size(), 6);
  out.resize(8 + n);
  return out;
}

Result<DemTile> UnpackV1(const TileId& id, const std::string& bytes, const std::string& where,
                         uint32_t size) {
  const size_t cells = size_t{size} * size;
  std::string raw(3 * cells * 4, '\0');
  uLongf n = raw.size();
  if (uncompress(reinterpret_cast<Bytef*>(raw.data()), &n,
                 reinterpret_cast<const Bytef*>(bytes.data() + 8), bytes.size() - 8) != Z_OK ||
      n != raw.size())
    return MakeError(ErrorCode::kCorrupt, where + "does not decompress");
  DemTile t;
  t.id = id;
  t.size = static_cast<int>(size);
  std::vector<float>* grids[3] = {&t.z_m, &t.count, &t.sigma_m};
  for (int g = 0; g < 3; ++g) {
    grids[g]->resize(cells);
    auto* dst = reinterpret_cast<uint8_t*>(grids[g]->data());
    const char* src = raw.data() + g * cells * 4;
    for (size_t i = 0; i < cells; ++i)
      for (int b = 0; b < 4; ++b) dst[4 * i + b] = static_cast<uint8_t>(src[b * cells + i]);
  }
  return t;
}

/// The value predicted for cell i of an n-wide grid from the cells before it (the
/// planar predictor left + up - up-left where all three are observed, else the left or
/// the upper one, else the previous observed value). Encoder and decoder share it.
inline int64_t Predict(const std::vector<int64_t>& v, const std::vector<uint8_t>& obs, size_t i,
                       size_t n, int64_t prev) {
  const bool has_l = i % n != 0 && obs[i - 1], has_u = i >= n && obs[i - n];
  if (has_l && has_u && obs[i - n - 1])
    return static_cast<int64_t>(static_cast<uint64_t>(v[i - 1]) + static_cast<uint64_t>(v[i - n]) -
                                static_cast<uint64_t>(v[i - n - 1]));
  if (has_l) return v[i - 1];
  if (has_u) return v[i - n];
  return prev;
}

/// x in steps of `step` per unit, rounded half away from zero; false if beyond kMaxSteps
/// (or NaN). Inline (a libm call per value costs as much as the rest of the packing).
inline bool ToSteps(float x, double step, int64_t& q) {
  const double s = static_cast<double>(x) * step;
  if (!(std::fabs(s) <= kMaxSteps)) return false;
  q = static_cast<int64_t>(s + (s >= 0 ? 0.5 : -0.5));
  return true;
}

/// Scratch grids of one thread, kept between tiles of up to 512 x 512 (a fresh 512 kB grid
/// per tile is page faults); larger tiles get their own, freed after.
struct Scratch {
  std::vector<uint8_t> obs, out;
  std::vector<int64_t> v;
  void Fit(size_t cells, bool packing) {
    if (obs.size() < cells) obs.resize(cells), v.resize(cells);
    if (packing && out.size() < 8 + cells * 31) out.resize(8 + cells * 31);
  }
};
constexpr size_t kKeptScratchCells = 512 * 512;
thread_local Scratch kept_scratch;

/// SDT2, or nothing if the tile does not fit it: an unobserved cell (z NaN) must have
/// count 0 and sigma NaN, an observed one a finite count and sigma, and every value must
/// be within kMaxSteps steps.
std::optional<std::string> PackV2(const DemTile& t) {
  const size_t n = static_cast<size_t>(t.size), cells = n * n, bitmap = (cells + 7) / 8;
  Scratch own;
  Scratch& sc = cells <= kKeptScratchCells ? kept_scratch : own;
  sc.Fit(cells, true);
  std::vector<uint8_t>& obs = sc.obs;
  std::vector<int64_t>& v = sc.v;
  uint8_t* const out = sc.out.data();
  std::memset(out + 8, 0, bitmap);
  for (size_t i = 0; i < cells; ++i) {
    obs[i] = !std::isnan(t.z_m[i]);
    if (!obs[i] && (t.count[i] != 0.0f || !std::isnan(t.sigma_m[i]))) return std::nullopt;
    out[8 + i / 8] |= static_cast<uint8_t>(obs[i] << (i % 8));
  }
  uint8_t* w = out + 8 + bitmap;
  const std::vector<float>* grids[3] = {&t.z_m, &t.count, &t.sigma_m};
  for (int g = 0; g < 3; ++g) {
    const float* src = grids[g]->data();
    for (size_t i = 0; i < cells; ++i)
      if (obs[i] && !ToSteps(src[i], kSteps[g], v[i])) return std::nullopt;  // NaN, inf too
    int64_t prev = 0;
    for (size_t i = 0; i < cells; ++i) {
      if (!obs[i]) continue;
      const int64_t d = static_cast<int64_t>(static_cast<uint64_t>(v[i]) -
                                             static_cast<uint64_t>(Predict(v, obs, i, n, prev)));
      prev = v[i];
      uint64_t z = (static_cast<uint64_t>(d) << 1) ^ static_cast<uint64_t>(d >> 63);  // zigzag
      while (z >= 0x80) {
        *w++ = static_cast<uint8_t>(z | 0x80);
        z >>= 7;
      }
      *w++ = static_cast<uint8_t>(z);
    }
  }
  std::string packed = Header(kMagic2, t.size);
  packed.append(reinterpret_cast<const char*>(out + 8), static_cast<size_t>(w - (out + 8)));
  return packed;
}

Result<DemTile> UnpackV2(const TileId& id, const std::string& bytes, const std::string& where,
                         uint32_t size) {
  const size_t n = size, cells = n * n, bitmap = (cells + 7) / 8;
  if (bytes.size() < 8 + bitmap)
    return MakeError(ErrorCode::kCorrupt, where + "truncated in its coverage bitmap");
  Scratch own;
  Scratch& sc = cells <= kKeptScratchCells ? kept_scratch : own;
  sc.Fit(cells, false);
  std::vector<uint8_t>& obs = sc.obs;
  std::vector<int64_t>& v = sc.v;
  const auto* in = reinterpret_cast<const uint8_t*>(bytes.data());
  const uint8_t* const end = in + bytes.size();
  for (size_t i = 0; i < cells; ++i) obs[i] = (in[8 + i / 8] >> (i % 8)) & 1;
  DemTile t = DemTile::Empty(id, static_cast<int>(size));
  std::vector<float>* grids[3] = {&t.z_m, &t.count, &t.sigma_m};
  const uint8_t* r = in + 8 + bitmap;
  static const char* kNames[3] = {"elevation", "count", "sigma"};
  for (int g = 0; g < 3; ++g) {
    float* dst = grids[g]->data();
    const double step = kSteps[g];
    int64_t prev = 0;
    for (size_t i = 0; i < cells; ++i) {
      if (!obs[i]) continue;
      uint64_t z = 0;
      for (int shift = 0;; shift += 7) {
        if (r == end || shift > 63)
          return MakeError(ErrorCode::kCorrupt, where + kNames[g] + " of cell " +
                                                    std::to_string(i) + " truncated at byte " +
                                                    std::to_string(r - in));
        const uint8_t b = *r++;
        z |= static_cast<uint64_t>(b & 0x7f) << shift;
        if (!(b & 0x80)) break;
      }
      const uint64_t d = (z >> 1) ^ (~(z & 1) + 1);  // un-zigzag
      v[i] = static_cast<int64_t>(static_cast<uint64_t>(Predict(v, obs, i, n, prev)) + d);
      prev = v[i];
      if (!(std::fabs(static_cast<double>(v[i])) <= kMaxSteps))
        return MakeError(ErrorCode::kCorrupt,
                         where + kNames[g] + " of cell " + std::to_string(i) + " out of range");
      dst[i] = static_cast<float>(static_cast<double>(v[i]) / step);
    }
  }
  if (r != end)
    return MakeError(ErrorCode::kCorrupt,
                     where + std::to_string(end - r) + " bytes after the grids");
  return t;
}

}  // namespace

DemTile DemTile::Empty(TileId id, int size) {
  if (size <= 0) throw std::invalid_argument("DemTile::Empty: size must be positive");
  const size_t cells = static_cast<size_t>(size) * static_cast<size_t>(size);
  DemTile t;
  t.id = id;
  t.size = size;
  t.z_m.assign(cells, kNaN);
  t.count.assign(cells, 0.0f);
  t.sigma_m.assign(cells, kNaN);
  return t;
}

bool DemTile::AnyObserved() const {
  return std::any_of(z_m.begin(), z_m.end(), [](float z) { return !std::isnan(z); });
}

void QuantizeDemTile(DemTile& t, const PixelRect& rect) {
  std::vector<float>* grids[3] = {&t.z_m, &t.count, &t.sigma_m};
  const int n = t.size;
  for (int r = std::max(0, rect.r0); r <= std::min(n - 1, rect.r1); ++r) {
    for (int c = std::max(0, rect.c0); c <= std::min(n - 1, rect.c1); ++c) {
      const size_t i = static_cast<size_t>(r) * n + c;
      if (std::isnan(t.z_m[i])) continue;
      for (int g = 0; g < 3; ++g) {
        float& x = (*grids[g])[i];
        int64_t q = 0;
        if (ToSteps(x, kSteps[g], q)) x = static_cast<float>(static_cast<double>(q) / kSteps[g]);
      }
    }
  }
}

void QuantizeDemTile(DemTile& t) { QuantizeDemTile(t, {0, 0, t.size - 1, t.size - 1}); }

std::string PackDemTile(const DemTile& t) {
  CheckGrids(t, "PackDemTile");
  if (auto v2 = PackV2(t)) return std::move(*v2);
  return PackV1(t);
}

Result<DemTile> UnpackDemTile(const TileId& id, const std::string& bytes) {
  const std::string where = "DEM tile " + id.ToString() + ": ";
  const bool v1 = bytes.size() >= 8 && std::memcmp(bytes.data(), kMagic1, 4) == 0;
  const bool v2 = bytes.size() >= 8 && std::memcmp(bytes.data(), kMagic2, 4) == 0;
  if (!v1 && !v2) return MakeError(ErrorCode::kCorrupt, where + "not a packed DEM tile");
  uint32_t size = 0;
  std::memcpy(&size, bytes.data() + 4, 4);
  if (size == 0 || size > kMaxSize)
    return MakeError(ErrorCode::kCorrupt, where + "size " + std::to_string(size));
  return v1 ? UnpackV1(id, bytes, where, size) : UnpackV2(id, bytes, where, size);
}

}  // namespace strata::mapping
