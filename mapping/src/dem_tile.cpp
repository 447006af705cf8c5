#include "strata/mapping/dem_tile.h"

#include <cpl_conv.h>
#include <cpl_error.h>
#include <cpl_vsi.h>
#include <gdal.h>
#include <ogr_srs_api.h>

#include <algorithm>
#include <atomic>
#include <bit>
#include <cmath>
#include <cstring>
#include <limits>
#include <memory>
#include <mutex>
#include <stdexcept>

namespace strata::mapping {
namespace {

constexpr uint32_t kMax24 = (1u << 24) - 1;
constexpr double kGeoTiffNoData = -9999.0;

/// round(v) clamped to [0, 2^24 - 1]; NaN is never passed in.
uint32_t Clamp24(double v) {
  const double r = std::round(v);
  if (!(r > 0)) return 0;
  if (r >= kMax24) return kMax24;
  return static_cast<uint32_t>(r);
}

void Split24(uint32_t n, uint8_t rgb[3]) {
  rgb[0] = static_cast<uint8_t>(n >> 16 & 255);
  rgb[1] = static_cast<uint8_t>(n >> 8 & 255);
  rgb[2] = static_cast<uint8_t>(n & 255);
}

uint32_t Join24(const uint8_t rgb[3]) {
  return uint32_t{rgb[0]} << 16 | uint32_t{rgb[1]} << 8 | uint32_t{rgb[2]};
}

void EnsureGdal() {
  static std::once_flag once;
  std::call_once(once, [] { GDALAllRegister(); });
}

/// A /vsimem/ path unique within the process (encodings may run on several threads).
std::string MemPath(const char* ext) {
  static std::atomic<uint64_t> next{0};
  return "/vsimem/strata_dem_tile_" + std::to_string(next.fetch_add(1)) + ext;
}

struct DatasetCloser {
  void operator()(void* ds) const { GDALClose(ds); }
};
using Dataset = std::unique_ptr<void, DatasetCloser>;

struct SrsReleaser {
  void operator()(void* srs) const { OSRDestroySpatialReference(srs); }
};
using Srs = std::unique_ptr<void, SrsReleaser>;

Error GdalError(const std::string& what) {
  std::string msg = "GDAL: " + what;
  const char* last = CPLGetLastErrorMsg();
  if (last && *last) msg += std::string(": ") + last;
  return MakeError(ErrorCode::kInternal, msg);
}

/// The bytes of a closed /vsimem/ file, which is then removed (with any PAM sidecar).
Result<std::string> TakeMemFile(const std::string& path) {
  vsi_l_offset len = 0;
  GByte* data = VSIGetMemFileBuffer(path.c_str(), &len, FALSE);
  Result<std::string> out =
      data ? Result<std::string>(
                 std::string(reinterpret_cast<const char*>(data), static_cast<size_t>(len)))
           : Result<std::string>(GdalError("no output in " + path));
  VSIUnlink(path.c_str());
  VSIStatBufL st;
  const std::string aux = path + ".aux.xml";
  if (VSIStatL(aux.c_str(), &st) == 0) VSIUnlink(aux.c_str());
  return out;
}

size_t Cells(int size) { return static_cast<size_t>(size) * static_cast<size_t>(size); }

/// Whether the tile's grids have the sizes its `size` says (count and sigma only if `all`).
Result<void> CheckTile(const DemTile& tile, bool all) {
  if (tile.size <= 0) {
    return MakeError(ErrorCode::kInvalidArgument,
                     "DEM tile " + tile.id.ToString() + " has size " + std::to_string(tile.size));
  }
  const size_t n = Cells(tile.size);
  if (tile.z_m.size() != n || (all && (tile.count.size() != n || tile.sigma_m.size() != n))) {
    return MakeError(ErrorCode::kInvalidArgument,
                     "DEM tile " + tile.id.ToString() + " grids do not have " +
                         std::to_string(tile.size) + "x" + std::to_string(tile.size) + " cells");
  }
  return {};
}

}  // namespace

void TerrariumEncode(double h_m, uint8_t rgb[3]) {
  if (std::isnan(h_m)) h_m = 0;
  Split24(Clamp24((h_m + 32768.0) * 256.0), rgb);
}

double TerrariumDecode(const uint8_t rgb[3]) {
  return rgb[0] * 256.0 + rgb[1] + rgb[2] / 256.0 - 32768.0;
}

void MapboxEncode(double h_m, uint8_t rgb[3]) {
  if (std::isnan(h_m)) h_m = 0;
  Split24(Clamp24((h_m + 10000.0) * 10.0), rgb);
}

double MapboxDecode(const uint8_t rgb[3]) { return -10000.0 + Join24(rgb) / 10.0; }

void FillFromNeighbours(std::vector<float>& z, int size) {
  if (size < 0 || z.size() != Cells(size)) {
    throw std::invalid_argument("FillFromNeighbours: grid is not size x size");
  }
  // Multi-source breadth-first search over 8-neighbours: every NaN cell takes the value of
  // an observed cell at the smallest Chebyshev distance (ties: the first reached, in
  // row-major order of the sources), so the result is deterministic.
  std::vector<int> queue;
  queue.reserve(z.size());
  for (size_t i = 0; i < z.size(); ++i) {
    if (!std::isnan(z[i])) queue.push_back(static_cast<int>(i));
  }
  if (queue.empty() || queue.size() == z.size()) return;
  static constexpr int kDr[8] = {-1, 0, 0, 1, -1, -1, 1, 1};
  static constexpr int kDc[8] = {0, -1, 1, 0, -1, 1, -1, 1};
  for (size_t head = 0; head < queue.size(); ++head) {
    const int i = queue[head];
    const int r = i / size, c = i % size;
    for (int k = 0; k < 8; ++k) {
      const int rr = r + kDr[k], cc = c + kDc[k];
      if (rr < 0 || rr >= size || cc < 0 || cc >= size) continue;
      const int j = rr * size + cc;
      if (!std::isnan(z[j])) continue;
      z[j] = z[i];
      queue.push_back(j);
    }
  }
}

Result<std::string> EncodeDemPng(const DemTile& tile, DemEncoding encoding) {
  if (auto ok = CheckTile(tile, false); !ok) return ok.error();
  const int n = tile.size;
  std::vector<float> z = tile.z_m;
  FillFromNeighbours(z, n);
  std::vector<uint8_t> rgb(Cells(n) * 3);
  for (size_t i = 0; i < z.size(); ++i) {
    const double h = std::isnan(z[i]) ? 0.0 : z[i];  // all unobserved: height 0
    if (encoding == DemEncoding::kTerrarium) {
      TerrariumEncode(h, &rgb[3 * i]);
    } else {
      MapboxEncode(h, &rgb[3 * i]);
    }
  }

  auto png = EncodePng(rgb, n, n, 3);
  if (!png)
    return MakeError(png.error().code, "tile " + tile.id.ToString() + ": " + png.error().message);
  return png;
}

Result<std::string> EncodePng(const std::vector<uint8_t>& pixels, int width, int height,
                              int bands) {
  if (width <= 0 || height <= 0 || (bands != 3 && bands != 4) ||
      pixels.size() != static_cast<size_t>(width) * height * bands)
    return MakeError(ErrorCode::kInvalidArgument, "PNG: pixels are not width x height x bands");
  EnsureGdal();
  CPLErrorReset();
  GDALDriverH mem_driver = GDALGetDriverByName("MEM");
  GDALDriverH png_driver = GDALGetDriverByName("PNG");
  if (!mem_driver || !png_driver) return GdalError("MEM or PNG driver missing");
  Dataset mem(GDALCreate(mem_driver, "", width, height, bands, GDT_Byte, nullptr));
  if (!mem) return GdalError("cannot create a MEM dataset");
  // Pixel-interleaved buffer: pixel stride `bands`, line stride bands * width, band stride 1.
  if (GDALDatasetRasterIO(mem.get(), GF_Write, 0, 0, width, height,
                          const_cast<uint8_t*>(pixels.data()), width, height, GDT_Byte, bands,
                          nullptr, bands, bands * width, 1) != CE_None) {
    return GdalError("cannot write the pixels");
  }
  for (int b = 1; b <= bands; ++b) {
    GDALSetRasterColorInterpretation(GDALGetRasterBand(mem.get(), b),
                                     static_cast<GDALColorInterp>(GCI_RedBand + b - 1));
  }
  const std::string path = MemPath(".png");
  Dataset png(
      GDALCreateCopy(png_driver, path.c_str(), mem.get(), FALSE, nullptr, nullptr, nullptr));
  if (!png) {
    Error e = GdalError("PNG encoding failed");
    VSIUnlink(path.c_str());
    return e;
  }
  png.reset();  // flushes and closes the file
  return TakeMemFile(path);
}

Result<std::string> EncodeDemGeoTiff(const DemTile& tile) {
  if (auto ok = CheckTile(tile, true); !ok) return ok.error();
  if (!IsValidTile(tile.id)) {
    return MakeError(ErrorCode::kInvalidArgument, "invalid tile " + tile.id.ToString());
  }
  const int n = tile.size;
  const size_t cells = Cells(n);
  std::vector<float> bands[3] = {tile.z_m, tile.count, tile.sigma_m};
  for (size_t i = 0; i < cells; ++i) {
    if (std::isnan(bands[0][i])) bands[0][i] = static_cast<float>(kGeoTiffNoData);
    if (std::isnan(bands[1][i])) bands[1][i] = 0.0f;
    if (std::isnan(bands[2][i])) bands[2][i] = static_cast<float>(kGeoTiffNoData);
  }

  EnsureGdal();
  CPLErrorReset();
  GDALDriverH driver = GDALGetDriverByName("GTiff");
  if (!driver) return GdalError("GTiff driver missing");
  Srs srs(OSRNewSpatialReference(nullptr));
  if (!srs || OSRImportFromEPSG(srs.get(), 3857) != OGRERR_NONE) {
    return GdalError("cannot build EPSG:3857");
  }
  OSRSetAxisMappingStrategy(srs.get(), OAMS_TRADITIONAL_GIS_ORDER);

  const std::string path = MemPath(".tif");
  const char* options[] = {"COMPRESS=DEFLATE", "PREDICTOR=3", nullptr};
  Result<std::string> out = std::string();
  {
    Dataset ds(GDALCreate(driver, path.c_str(), n, n, 3, GDT_Float32, const_cast<char**>(options)));
    if (!ds) return GdalError("cannot create a GeoTIFF for tile " + tile.id.ToString());
    const MercatorRect b = TileBounds(tile.id);
    const double px = (b.x1 - b.x0) / n;
    double gt[6] = {b.x0, px, 0.0, b.y1, 0.0, -px};
    bool ok = GDALSetGeoTransform(ds.get(), gt) == CE_None &&
              GDALSetSpatialRef(ds.get(), static_cast<OGRSpatialReferenceH>(srs.get())) == CE_None;
    static const char* const kNames[3] = {"elevation_m", "count", "sigma_m"};
    for (int k = 0; ok && k < 3; ++k) {
      GDALRasterBandH band = GDALGetRasterBand(ds.get(), k + 1);
      GDALSetDescription(band, kNames[k]);
      ok = GDALRasterIO(band, GF_Write, 0, 0, n, n, bands[k].data(), n, n, GDT_Float32, 0, 0) ==
           CE_None;
    }
    // TIFFTAG_GDAL_NODATA holds one value for the whole dataset (GDAL warns and keeps the
    // last one set if the bands differ), so -9999 is the dataset's nodata; the count band
    // never holds it, its "no observation" is a count of 0.
    ok = ok && GDALSetRasterNoDataValue(GDALGetRasterBand(ds.get(), 1), kGeoTiffNoData) == CE_None;
    if (!ok) out = GdalError("cannot write the GeoTIFF of tile " + tile.id.ToString());
  }  // closed: the file is complete
  if (!out) {
    VSIUnlink(path.c_str());
    return out;
  }
  return TakeMemFile(path);
}

std::string EncodeDemF32(const DemTile& tile) {
  if (tile.size < 0 || tile.z_m.size() != Cells(tile.size)) {
    throw std::invalid_argument("EncodeDemF32: tile " + tile.id.ToString() +
                                " elevations are not size x size");
  }
  std::string out(tile.z_m.size() * sizeof(float), '\0');
  if constexpr (std::endian::native == std::endian::little) {
    std::memcpy(out.data(), tile.z_m.data(), out.size());
  } else {
    for (size_t i = 0; i < tile.z_m.size(); ++i) {
      const uint32_t u = std::bit_cast<uint32_t>(tile.z_m[i]);
      for (int k = 0; k < 4; ++k) out[4 * i + k] = static_cast<char>(u >> (8 * k) & 255);
    }
  }
  return out;
}

}  // namespace strata::mapping
