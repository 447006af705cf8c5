#include "strata/mapping/dem_tile.h"

#include <cpl_string.h>
#include <cpl_vsi.h>
#include <gdal.h>
#include <gtest/gtest.h>
#include <ogr_srs_api.h>

#include <algorithm>
#include <cmath>
#include <cstdlib>
#include <cstring>
#include <limits>
#include <string>
#include <vector>

namespace strata::mapping {
namespace {

constexpr float kNan = std::numeric_limits<float>::quiet_NaN();
constexpr double kTerrariumHalfStep = 1.0 / 512;
constexpr double kMapboxHalfStep = 0.05;

double TerrariumRoundTrip(double h) {
  uint8_t rgb[3];
  TerrariumEncode(h, rgb);
  return TerrariumDecode(rgb);
}

double MapboxRoundTrip(double h) {
  uint8_t rgb[3];
  MapboxEncode(h, rgb);
  return MapboxDecode(rgb);
}

// ---------------------------------------------------------------- Terrarium

TEST(Terrarium, PublishedExampleIsZero) {
  const uint8_t zero[3] = {128, 0, 0};
  EXPECT_EQ(TerrariumDecode(zero), 0.0);
  uint8_t rgb[3];
  TerrariumEncode(0.0, rgb);
  EXPECT_EQ(rgb[0], 128);
  EXPECT_EQ(rgb[1], 0);
  EXPECT_EQ(rgb[2], 0);
  const uint8_t one[3] = {128, 1, 0};  // 1 m
  EXPECT_EQ(TerrariumDecode(one), 1.0);
  const uint8_t quarter[3] = {127, 255, 192};  // -0.25 m
  EXPECT_EQ(TerrariumDecode(quarter), -0.25);
}

TEST(Terrarium, RoundTripsExtremeHeightsWithinHalfAStep) {
  for (double h : {-32768.0, -11000.0, -10000.0, -0.001, 0.0, 8848.0, 8848.86, 32767.99}) {
    EXPECT_NEAR(TerrariumRoundTrip(h), h, kTerrariumHalfStep) << h;
  }
  EXPECT_EQ(TerrariumRoundTrip(-32768.0), -32768.0);
  EXPECT_EQ(TerrariumRoundTrip(-11000.0), -11000.0);
}

TEST(Terrarium, RoundTripsASweepWithinHalfAStep) {
  for (double h = -32768.0; h < 32767.99; h += 3.14159) {
    ASSERT_NEAR(TerrariumRoundTrip(h), h, kTerrariumHalfStep + 1e-9) << h;
  }
}

TEST(Terrarium, RoundsToTheNearestStepRatherThanTruncating) {
  // 0.0039 m is 0.9984 steps of 1/256 m: rounding gives one step, truncation zero.
  EXPECT_EQ(TerrariumRoundTrip(0.0039), 1.0 / 256);
  uint8_t rgb[3];
  TerrariumEncode(0.0039, rgb);
  EXPECT_EQ(rgb[0], 128);
  EXPECT_EQ(rgb[1], 0);
  EXPECT_EQ(rgb[2], 1);
  // Below zero as well: -0.0039 m is the step below 0, not 0.
  EXPECT_EQ(TerrariumRoundTrip(-0.0039), -1.0 / 256);
  EXPECT_EQ(TerrariumRoundTrip(0.0019), 0.0);
}

TEST(Terrarium, ClampsToTheRepresentableRange) {
  uint8_t rgb[3];
  TerrariumEncode(-40000.0, rgb);
  EXPECT_EQ(TerrariumDecode(rgb), -32768.0);
  EXPECT_EQ(rgb[0], 0);
  EXPECT_EQ(rgb[1], 0);
  EXPECT_EQ(rgb[2], 0);
  TerrariumEncode(40000.0, rgb);
  EXPECT_EQ(TerrariumDecode(rgb), 32768.0 - 1.0 / 256);
  EXPECT_EQ(rgb[0], 255);
  EXPECT_EQ(rgb[1], 255);
  EXPECT_EQ(rgb[2], 255);
  EXPECT_EQ(TerrariumRoundTrip(-std::numeric_limits<double>::infinity()), -32768.0);
  EXPECT_EQ(TerrariumRoundTrip(std::numeric_limits<double>::infinity()), 32768.0 - 1.0 / 256);
  EXPECT_EQ(TerrariumRoundTrip(std::nan("")), 0.0);
}

// ---------------------------------------------------------------- Mapbox

TEST(Mapbox, PublishedExampleIsZero) {
  // 100000 = 1 * 65536 + 134 * 256 + 160.
  const uint8_t zero[3] = {1, 134, 160};
  EXPECT_EQ(MapboxDecode(zero), 0.0);
  uint8_t rgb[3];
  MapboxEncode(0.0, rgb);
  EXPECT_EQ(rgb[0], 1);
  EXPECT_EQ(rgb[1], 134);
  EXPECT_EQ(rgb[2], 160);
  const uint8_t lowest[3] = {0, 0, 0};
  EXPECT_EQ(MapboxDecode(lowest), -10000.0);
}

TEST(Mapbox, RoundTripsExtremeHeightsWithinHalfAStep) {
  for (double h : {-10000.0, -9999.95, -1234.56, 0.0, 8848.0, 8848.86, 1667721.5}) {
    EXPECT_NEAR(MapboxRoundTrip(h), h, kMapboxHalfStep + 1e-9) << h;
  }
  EXPECT_EQ(MapboxRoundTrip(-10000.0), -10000.0);
  EXPECT_EQ(MapboxRoundTrip(1667721.5), 1667721.5);
}

TEST(Mapbox, RoundTripsASweepWithinHalfAStep) {
  for (double h = -10000.0; h <= 1667721.5; h += 77.7777) {
    ASSERT_NEAR(MapboxRoundTrip(h), h, kMapboxHalfStep + 1e-9) << h;
  }
}

TEST(Mapbox, RoundsToTheNearestStepRatherThanTruncating) {
  EXPECT_NEAR(MapboxRoundTrip(0.06), 0.1, 1e-9);  // truncation would give 0
  uint8_t rgb[3];
  MapboxEncode(0.06, rgb);
  EXPECT_EQ(rgb[0], 1);
  EXPECT_EQ(rgb[1], 134);
  EXPECT_EQ(rgb[2], 161);
  EXPECT_NEAR(MapboxRoundTrip(-0.06), -0.1, 1e-9);
  EXPECT_EQ(MapboxRoundTrip(0.04), 0.0);
}

TEST(Mapbox, ClampsToItsRange) {
  EXPECT_EQ(MapboxRoundTrip(-11000.0), -10000.0);
  EXPECT_EQ(MapboxRoundTrip(-32768.0), -10000.0);
  EXPECT_EQ(MapboxRoundTrip(2e6), 1667721.5);
  uint8_t rgb[3];
  MapboxEncode(2e6, rgb);
  EXPECT_EQ(rgb[0], 255);
  EXPECT_EQ(rgb[1], 255);
  EXPECT_EQ(rgb[2], 255);
  EXPECT_EQ(MapboxRoundTrip(std::nan("")), 0.0);
}

// ---------------------------------------------------------------- DemTile

TEST(DemTile, EmptyHasNoObservedCell) {
  const DemTile t = DemTile::Empty({5, 3, 7}, 16);
  EXPECT_EQ(t.id, (TileId{5, 3, 7}));
  EXPECT_EQ(t.size, 16);
  ASSERT_EQ(t.z_m.size(), 256u);
  ASSERT_EQ(t.count.size(), 256u);
  ASSERT_EQ(t.sigma_m.size(), 256u);
  for (size_t i = 0; i < t.z_m.size(); ++i) {
    EXPECT_TRUE(std::isnan(t.z_m[i]));
    EXPECT_EQ(t.count[i], 0.0f);
    EXPECT_TRUE(std::isnan(t.sigma_m[i]));
  }
  EXPECT_FALSE(t.AnyObserved());
  EXPECT_EQ(DemTile::Empty({0, 0, 0}).z_m.size(), 256u * 256u);
  EXPECT_THROW(DemTile::Empty({0, 0, 0}, 0), std::invalid_argument);
}

TEST(DemTile, OneCellMakesItObserved) {
  DemTile t = DemTile::Empty({1, 0, 1}, 8);
  t.z_m[63] = -500.0f;
  EXPECT_TRUE(t.AnyObserved());
}

// ---------------------------------------------------------------- FillFromNeighbours

int Chebyshev(int a, int b, int size) {
  return std::max(std::abs(a / size - b / size), std::abs(a % size - b % size));
}

TEST(FillFromNeighbours, FillsEveryCellFromANearestObservedCell) {
  constexpr int n = 24;
  std::vector<float> z(n * n, kNan);
  std::vector<int> observed;
  for (int r = 5; r < 9; ++r) {
    for (int c = 10; c < 15; ++c) {
      z[r * n + c] = static_cast<float>(-100 - r * n - c);  // distinct values
      observed.push_back(r * n + c);
    }
  }
  z[20 * n + 2] = 7.0f;  // a second, lone observation
  observed.push_back(20 * n + 2);
  const std::vector<float> before = z;
  FillFromNeighbours(z, n);
  for (int i = 0; i < n * n; ++i) {
    ASSERT_FALSE(std::isnan(z[i])) << i;
    if (!std::isnan(before[i])) {
      EXPECT_EQ(z[i], before[i]) << i;
      continue;
    }
    int nearest = n;
    int source = -1;
    for (int o : observed) {
      nearest = std::min(nearest, Chebyshev(i, o, n));
      if (before[o] == z[i]) source = o;
    }
    ASSERT_GE(source, 0) << "cell " << i << " got a value no cell had";
    EXPECT_EQ(Chebyshev(i, source, n), nearest) << i;
  }
  // Deterministic.
  std::vector<float> again = before;
  FillFromNeighbours(again, n);
  EXPECT_EQ(std::memcmp(again.data(), z.data(), z.size() * sizeof(float)), 0);
}

TEST(FillFromNeighbours, LeavesAllNanAndFullGridsAlone) {
  std::vector<float> z(9, kNan);
  FillFromNeighbours(z, 3);
  for (float v : z) {
    EXPECT_TRUE(std::isnan(v));
  }
  std::vector<float> full = {1, 2, 3, 4};
  FillFromNeighbours(full, 2);
  EXPECT_EQ(full, (std::vector<float>{1, 2, 3, 4}));
  std::vector<float> none;
  FillFromNeighbours(none, 0);
  EXPECT_TRUE(none.empty());
  EXPECT_THROW(FillFromNeighbours(full, 3), std::invalid_argument);
}

TEST(FillFromNeighbours, OneObservationFillsTheGrid) {
  std::vector<float> z(16 * 16, kNan);
  z[0] = -42.5f;
  FillFromNeighbours(z, 16);
  for (float v : z) {
    EXPECT_EQ(v, -42.5f);
  }
}

// ---------------------------------------------------------------- encodings

/// A dataset opened from encoded bytes, removed again on destruction.
class OpenedBytes {
 public:
  explicit OpenedBytes(const std::string& bytes) {
    GDALAllRegister();
    static int next = 0;
    path_ = "/vsimem/dem_tile_test_" + std::to_string(next++);
    VSILFILE* f = VSIFileFromMemBuffer(path_.c_str(),
                                       reinterpret_cast<GByte*>(const_cast<char*>(bytes.data())),
                                       static_cast<vsi_l_offset>(bytes.size()), FALSE);
    if (f) VSIFCloseL(f);
    ds_ = GDALOpen(path_.c_str(), GA_ReadOnly);
  }
  ~OpenedBytes() {
    if (ds_) GDALClose(ds_);
    VSIUnlink(path_.c_str());
  }
  OpenedBytes(const OpenedBytes&) = delete;
  OpenedBytes& operator=(const OpenedBytes&) = delete;
  GDALDatasetH get() const { return ds_; }
  std::string driver() const { return GDALGetDriverShortName(GDALGetDatasetDriver(ds_)); }

  template <class T>
  std::vector<T> Band(int b, GDALDataType type) const {
    const int w = GDALGetRasterXSize(ds_), h = GDALGetRasterYSize(ds_);
    std::vector<T> v(static_cast<size_t>(w) * h);
    const CPLErr err =
        GDALRasterIO(GDALGetRasterBand(ds_, b), GF_Read, 0, 0, w, h, v.data(), w, h, type, 0, 0);
    EXPECT_EQ(err, CE_None);
    return v;
  }

 private:
  std::string path_;
  GDALDatasetH ds_ = nullptr;
};

/// A 32 x 32 tile with a sloping seabed, unobserved in a band and a corner.
DemTile SampleTile() {
  DemTile t = DemTile::Empty({16, 34567, 22222}, 32);
  for (int r = 0; r < t.size; ++r) {
    for (int c = 0; c < t.size; ++c) {
      const size_t i = static_cast<size_t>(r) * t.size + c;
      const bool hole = (r >= 10 && r < 14) || (r < 4 && c < 4);
      if (hole) continue;
      t.z_m[i] = static_cast<float>(-1200.0 + 3.37 * r - 1.91 * c + 0.001 * r * c);
      t.count[i] = static_cast<float>(1 + (r + c) % 9);
      t.sigma_m[i] = static_cast<float>(0.05 + 0.01 * c);
    }
  }
  return t;
}

void CheckPng(DemEncoding encoding, double half_step, double (*decode)(const uint8_t*)) {
  const DemTile t = SampleTile();
  const Result<std::string> png = EncodeDemPng(t, encoding);
  ASSERT_TRUE(png.ok()) << png.error().message;
  ASSERT_GE(png->size(), 8u);
  EXPECT_EQ(png->substr(0, 8), std::string("\x89PNG\r\n\x1a\n", 8));
  const OpenedBytes ds(*png);
  ASSERT_NE(ds.get(), nullptr);
  EXPECT_EQ(ds.driver(), "PNG");
  ASSERT_EQ(GDALGetRasterXSize(ds.get()), t.size);
  ASSERT_EQ(GDALGetRasterYSize(ds.get()), t.size);
  ASSERT_EQ(GDALGetRasterCount(ds.get()), 3);  // RGB, no alpha
  for (int b = 1; b <= 3; ++b) {
    EXPECT_EQ(GDALGetRasterDataType(GDALGetRasterBand(ds.get(), b)), GDT_Byte);
  }
  const auto r = ds.Band<uint8_t>(1, GDT_Byte);
  const auto g = ds.Band<uint8_t>(2, GDT_Byte);
  const auto bl = ds.Band<uint8_t>(3, GDT_Byte);
  std::vector<float> filled = t.z_m;
  FillFromNeighbours(filled, t.size);
  for (size_t i = 0; i < t.z_m.size(); ++i) {
    const uint8_t rgb[3] = {r[i], g[i], bl[i]};
    const double h = decode(rgb);
    if (std::isnan(t.z_m[i])) {
      EXPECT_NEAR(h, filled[i], half_step + 1e-6) << "unobserved cell " << i;
    } else {
      EXPECT_NEAR(h, t.z_m[i], half_step + 1e-6) << "cell " << i;
    }
  }
  // Each unobserved cell shows the height of one of its nearest observed cells.
  const int n = t.size;
  for (int i = 0; i < n * n; ++i) {
    if (!std::isnan(t.z_m[i])) continue;
    int nearest = n;
    for (int o = 0; o < n * n; ++o) {
      if (!std::isnan(t.z_m[o])) nearest = std::min(nearest, Chebyshev(i, o, n));
    }
    const uint8_t rgb[3] = {r[i], g[i], bl[i]};
    const double h = decode(rgb);
    bool from_nearest = false;
    for (int o = 0; o < n * n && !from_nearest; ++o) {
      from_nearest = !std::isnan(t.z_m[o]) && Chebyshev(i, o, n) == nearest &&
                     std::abs(h - t.z_m[o]) <= half_step + 1e-6;
    }
    EXPECT_TRUE(from_nearest) << "unobserved cell " << i << " shows " << h;
  }
}

TEST(EncodeDemPng, TerrariumDecodesToTheInputHeights) {
  CheckPng(DemEncoding::kTerrarium, kTerrariumHalfStep, &TerrariumDecode);
}

TEST(EncodeDemPng, MapboxDecodesToTheInputHeights) {
  CheckPng(DemEncoding::kMapbox, kMapboxHalfStep, &MapboxDecode);
}

TEST(EncodeDemPng, UnobservedTileIsHeightZero) {
  for (DemEncoding e : {DemEncoding::kTerrarium, DemEncoding::kMapbox}) {
    const DemTile t = DemTile::Empty({3, 1, 2}, 16);
    const Result<std::string> png = EncodeDemPng(t, e);
    ASSERT_TRUE(png.ok()) << png.error().message;
    const OpenedBytes ds(*png);
    ASSERT_NE(ds.get(), nullptr);
    const auto r = ds.Band<uint8_t>(1, GDT_Byte);
    const auto g = ds.Band<uint8_t>(2, GDT_Byte);
    const auto b = ds.Band<uint8_t>(3, GDT_Byte);
    for (size_t i = 0; i < r.size(); ++i) {
      const uint8_t rgb[3] = {r[i], g[i], b[i]};
      const double h = e == DemEncoding::kTerrarium ? TerrariumDecode(rgb) : MapboxDecode(rgb);
      EXPECT_EQ(h, 0.0) << i;
    }
  }
}

TEST(EncodeDemPng, RejectsAMalformedTile) {
  DemTile t = DemTile::Empty({3, 1, 2}, 16);
  t.z_m.pop_back();
  const Result<std::string> png = EncodeDemPng(t, DemEncoding::kTerrarium);
  ASSERT_FALSE(png.ok());
  EXPECT_EQ(png.error().code, ErrorCode::kInvalidArgument);
}

TEST(EncodeDemGeoTiff, CarriesTheTileGeoreferenceAndValues) {
  const DemTile t = SampleTile();
  const Result<std::string> tif = EncodeDemGeoTiff(t);
  ASSERT_TRUE(tif.ok()) << tif.error().message;
  const OpenedBytes ds(*tif);
  ASSERT_NE(ds.get(), nullptr);
  EXPECT_EQ(ds.driver(), "GTiff");
  ASSERT_EQ(GDALGetRasterXSize(ds.get()), t.size);
  ASSERT_EQ(GDALGetRasterYSize(ds.get()), t.size);
  ASSERT_EQ(GDALGetRasterCount(ds.get()), 3);

  double gt[6];
  ASSERT_EQ(GDALGetGeoTransform(ds.get(), gt), CE_None);
  const MercatorRect b = TileBounds(t.id);
  EXPECT_NEAR(gt[0], b.x0, 1e-6);
  EXPECT_NEAR(gt[3], b.y1, 1e-6);
  EXPECT_NEAR(gt[1], (b.x1 - b.x0) / t.size, 1e-9);
  EXPECT_NEAR(gt[5], -(b.y1 - b.y0) / t.size, 1e-9);
  EXPECT_EQ(gt[2], 0.0);
  EXPECT_EQ(gt[4], 0.0);
  EXPECT_NEAR(gt[0] + gt[1] * t.size, b.x1, 1e-6);
  EXPECT_NEAR(gt[3] + gt[5] * t.size, b.y0, 1e-6);

  OGRSpatialReferenceH srs = GDALGetSpatialRef(ds.get());
  ASSERT_NE(srs, nullptr);
  const char* auth = OSRGetAuthorityName(srs, nullptr);
  const char* code = OSRGetAuthorityCode(srs, nullptr);
  ASSERT_NE(auth, nullptr);
  ASSERT_NE(code, nullptr);
  EXPECT_STREQ(auth, "EPSG");
  EXPECT_STREQ(code, "3857");

  const char* compression = GDALGetMetadataItem(ds.get(), "COMPRESSION", "IMAGE_STRUCTURE");
  ASSERT_NE(compression, nullptr);
  EXPECT_STREQ(compression, "DEFLATE");

  for (int band = 1; band <= 3; ++band) {
    GDALRasterBandH h = GDALGetRasterBand(ds.get(), band);
    EXPECT_EQ(GDALGetRasterDataType(h), GDT_Float32);
    int has_nodata = 0;
    const double nodata = GDALGetRasterNoDataValue(h, &has_nodata);
    EXPECT_TRUE(has_nodata) << band;
    // One nodata value per GeoTIFF: -9999 for all bands (count never holds it).
    EXPECT_EQ(nodata, -9999.0) << band;
  }
  EXPECT_STREQ(GDALGetDescription(GDALGetRasterBand(ds.get(), 1)), "elevation_m");

  const auto z = ds.Band<float>(1, GDT_Float32);
  const auto count = ds.Band<float>(2, GDT_Float32);
  const auto sigma = ds.Band<float>(3, GDT_Float32);
  for (size_t i = 0; i < t.z_m.size(); ++i) {
    if (std::isnan(t.z_m[i])) {
      EXPECT_EQ(z[i], -9999.0f) << i;
      EXPECT_EQ(count[i], 0.0f) << i;
      EXPECT_EQ(sigma[i], -9999.0f) << i;
    } else {
      EXPECT_EQ(z[i], t.z_m[i]) << i;
      EXPECT_EQ(count[i], t.count[i]) << i;
      EXPECT_EQ(sigma[i], t.sigma_m[i]) << i;
    }
  }
}

TEST(EncodeDemGeoTiff, WorksForTheWorldTileAndAnEmptyTile) {
  const DemTile t = DemTile::Empty({0, 0, 0}, 64);
  const Result<std::string> tif = EncodeDemGeoTiff(t);
  ASSERT_TRUE(tif.ok()) << tif.error().message;
  const OpenedBytes ds(*tif);
  ASSERT_NE(ds.get(), nullptr);
  double gt[6];
  ASSERT_EQ(GDALGetGeoTransform(ds.get(), gt), CE_None);
  EXPECT_NEAR(gt[0], -20037508.342789244, 1e-6);
  EXPECT_NEAR(gt[3], 20037508.342789244, 1e-6);
  EXPECT_NEAR(gt[1], 2 * 20037508.342789244 / 64, 1e-9);
  for (float v : ds.Band<float>(1, GDT_Float32)) {
    EXPECT_EQ(v, -9999.0f);
  }
}

TEST(EncodeDemGeoTiff, RejectsAMalformedTile) {
  DemTile t = DemTile::Empty({3, 1, 2}, 16);
  t.sigma_m.resize(3);
  const Result<std::string> bad_grid = EncodeDemGeoTiff(t);
  ASSERT_FALSE(bad_grid.ok());
  EXPECT_EQ(bad_grid.error().code, ErrorCode::kInvalidArgument);
  const Result<std::string> bad_id = EncodeDemGeoTiff(DemTile::Empty({3, 8, 0}, 16));
  ASSERT_FALSE(bad_id.ok());
  EXPECT_EQ(bad_id.error().code, ErrorCode::kInvalidArgument);
}

TEST(EncodeDem, LeavesNoFilesInVsimem) {
  const DemTile t = SampleTile();
  ASSERT_TRUE(EncodeDemPng(t, DemEncoding::kTerrarium).ok());
  ASSERT_TRUE(EncodeDemPng(t, DemEncoding::kMapbox).ok());
  ASSERT_TRUE(EncodeDemGeoTiff(t).ok());
  char** files = VSIReadDir("/vsimem/");
  for (int i = 0; files && files[i]; ++i) {
    EXPECT_EQ(std::string(files[i]).find("strata_dem_tile_"), std::string::npos) << files[i];
  }
  CSLDestroy(files);
}

TEST(EncodeDemF32, IsRawLittleEndianFloatsWithNan) {
  DemTile t = DemTile::Empty({2, 1, 1}, 4);
  t.z_m[0] = -1234.5f;
  t.z_m[5] = 0.0f;
  t.z_m[15] = 8848.86f;
  const std::string bytes = EncodeDemF32(t);
  ASSERT_EQ(bytes.size(), 16u * 4u);
  for (size_t i = 0; i < 16; ++i) {
    uint32_t u = 0;
    for (int k = 0; k < 4; ++k) {
      u |= uint32_t{static_cast<uint8_t>(bytes[4 * i + k])} << (8 * k);
    }
    float v;
    std::memcpy(&v, &u, sizeof v);
    if (std::isnan(t.z_m[i])) {
      EXPECT_TRUE(std::isnan(v)) << i;
    } else {
      EXPECT_EQ(v, t.z_m[i]) << i;
    }
  }
  // -1234.5f is 0xC49A5000, least significant byte first.
  EXPECT_EQ(bytes.substr(0, 4), std::string("\x00\x50\x9a\xc4", 4));
  EXPECT_EQ(EncodeDemF32(DemTile::Empty({0, 0, 0})).size(), 256u * 256u * 4u);
}

}  // namespace
}  // namespace strata::mapping
