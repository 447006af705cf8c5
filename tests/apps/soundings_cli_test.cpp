// strata export soundings and strata eval dem as a user runs them (bench/dem_vs_gmt.sh).
#include <gtest/gtest.h>

#include <gdal_priv.h>
#include <ogr_spatialref.h>
#include <unistd.h>
#include "run_strata.h"

#include <algorithm>
#include <cmath>
#include <filesystem>
#include <fstream>
#include <nlohmann/json.hpp>
#include <regex>
#include <sstream>
#include <string>
#include <vector>

#include "strata/mapping/dem_evaluation.h"
#include "strata/mapping/site_frame.h"
#include "strata/mapping/sounding_projection.h"

namespace {

namespace fs = std::filesystem;

using strata::testing::Strata;

const strata::mapping::Geodetic kOrigin{53.0, -9.5, 12.0};  // in UTM zone 29N

/// The site origin in EPSG:32629, through OGR directly.
void OriginUtm(double& x, double& y) {
  OGRSpatialReference geo, utm;
  geo.importFromEPSG(4326);
  utm.importFromEPSG(32629);
  geo.SetAxisMappingStrategy(OAMS_TRADITIONAL_GIS_ORDER);
  utm.SetAxisMappingStrategy(OAMS_TRADITIONAL_GIS_ORDER);
  std::unique_ptr<OGRCoordinateTransformation> t(OGRCreateCoordinateTransformation(&geo, &utm));
  x = kOrigin.lon_deg, y = kOrigin.lat_deg;
  ASSERT_TRUE(t && t->Transform(1, &x, &y));
}

TEST(SoundingProjection, ProjectsTheDatumPositionAndKeepsMapHeights) {
  const strata::mapping::SiteFrame frame(kOrigin);
  const auto geographic = strata::mapping::SoundingProjection::Create(frame, "EPSG:4326");
  ASSERT_FALSE(geographic.ok());
  EXPECT_EQ(geographic.error().message, "'EPSG:4326' is not a projected CRS");
  auto projection = strata::mapping::SoundingProjection::Create(frame, "EPSG:32629");
  ASSERT_TRUE(projection.ok()) << projection.error().message;
  const std::vector<Eigen::Vector3f> points = {{0, 0, -5.25f}, {100, 0, -7.5f}};
  strata::mapping::ProjectedPoints out;
  ASSERT_TRUE(projection->Project(points, out).ok());
  ASSERT_EQ(out.x.size(), 2u);
  double x, y;
  OriginUtm(x, y);
  EXPECT_NEAR(out.x[0], x, 1e-6);
  EXPECT_NEAR(out.y[0], y, 1e-6);
  EXPECT_NEAR(out.x[1] - out.x[0], 100, 0.1);  // UTM scale and grid convergence
  EXPECT_EQ(out.z[0], -5.25);
  EXPECT_EQ(out.z[1], -7.5);
}

TEST(EvaluateDems, ComparesTheCommonCellsAndNamesAnotherGrid) {
  GDALAllRegister();
  const fs::path dir = fs::temp_directory_path() / ("strata-dem-eval-" + std::to_string(getpid()));
  fs::create_directories(dir);
  double ox, oy;
  OriginUtm(ox, oy);
  // 4 x 4 cells of 1 m around the origin at 1.5 m, one of them nodata; the truth is flat at 1 m.
  auto write = [&](const std::string& name, int n) {
    GDALDataset* ds = GetGDALDriverManager()->GetDriverByName("GTiff")->Create(
        (dir / name).string().c_str(), n, n, 1, GDT_Float32, nullptr);
    double gt[6] = {ox - 2, 1, 0, oy + 2, 0, -1};
    ds->SetGeoTransform(gt);
    OGRSpatialReference utm;
    utm.importFromEPSG(32629);
    ds->SetSpatialRef(&utm);
    std::vector<float> z(static_cast<size_t>(n) * n, 1.5f);
    z[5] = -9999;
    GDALRasterBand* band = ds->GetRasterBand(1);
    band->SetNoDataValue(-9999);
    EXPECT_EQ(band->RasterIO(GF_Write, 0, 0, n, n, z.data(), n, n, GDT_Float32, 0, 0, nullptr),
              CE_None);
    GDALClose(ds);
    return (dir / name).string();
  };
  const std::string a = write("a.tif", 4), b = write("b.tif", 5);
  strata::mapping::DemTruth truth{-20, -20, 1, 41, 41, [](double, double) { return 1.0; }};
  const strata::mapping::SiteFrame frame(kOrigin);
  const auto r = strata::mapping::EvaluateDems({a}, truth, frame);
  ASSERT_TRUE(r.ok()) << r.error().message;
  EXPECT_EQ(r->crs, "EPSG:32629");
  EXPECT_EQ(r->width, 4);
  EXPECT_EQ(r->cell_m, 1.0);
  EXPECT_EQ(r->compared_cells, 15u);
  EXPECT_EQ(r->outside_truth, 0u);
  ASSERT_EQ(r->dems.size(), 1u);
  EXPECT_EQ(r->dems[0].valid_cells, 15u);
  EXPECT_EQ(r->dems[0].mean_m, 0.5);
  EXPECT_EQ(r->dems[0].rms_m, 0.5);
  EXPECT_EQ(r->dems[0].max_abs_m, 0.5);
  EXPECT_EQ(r->dems[0].over_half_m, 0u);
  const auto other = strata::mapping::EvaluateDems({a, b}, truth, frame);
  ASSERT_FALSE(other.ok());
  EXPECT_EQ(other.error().message,
            b + " is not on the grid of " + a + " (same size, origin and cell size needed)");
  const auto missing = strata::mapping::EvaluateDems({(dir / "none.tif").string()}, truth, frame);
  ASSERT_FALSE(missing.ok());
  EXPECT_EQ(missing.error().message, "cannot open DEM " + (dir / "none.tif").string());
  fs::remove_all(dir);
}

class SoundingsCli : public ::testing::Test {
 protected:
  static void SetUpTestSuite() {
    dir_ = fs::temp_directory_path() / ("strata-soundings-cli-" + std::to_string(getpid()));
    ASSERT_EQ(Strata("simulate --scenario small --duration 40 --out " + (dir_ / "sim").string())
                  .exit_code,
              0);
  }
  static void TearDownTestSuite() { fs::remove_all(dir_); }
  static std::string Log() { return (dir_ / "sim/survey.slog").string(); }
  static std::string Poses() { return (dir_ / "sim/truth/trajectory.tum").string(); }
  static std::string Path(const std::string& name) { return (dir_ / name).string(); }
  static fs::path dir_;
};
fs::path SoundingsCli::dir_;

/// The true terrain's UTM GeoTIFF, sampled bilinearly (NaN outside it or at nodata).
class UtmTerrain {
 public:
  explicit UtmTerrain(const std::string& path) {
    GDALAllRegister();
    GDALDataset* ds = GDALDataset::Open(path.c_str(), GDAL_OF_RASTER | GDAL_OF_READONLY);
    if (!ds) return;
    ds->GetGeoTransform(gt_);
    w_ = ds->GetRasterXSize(), h_ = ds->GetRasterYSize();
    z_.resize(static_cast<size_t>(w_) * h_);
    if (ds->GetRasterBand(1)->RasterIO(GF_Read, 0, 0, w_, h_, z_.data(), w_, h_, GDT_Float32, 0, 0,
                                       nullptr) != CE_None)
      z_.clear();
    GDALClose(ds);
  }
  bool ok() const { return !z_.empty(); }
  double At(double x, double y) const {
    const double u = (x - gt_[0]) / gt_[1] - 0.5, v = (y - gt_[3]) / gt_[5] - 0.5;
    const int i = static_cast<int>(std::floor(u)), j = static_cast<int>(std::floor(v));
    if (i < 0 || j < 0 || i + 1 >= w_ || j + 1 >= h_) return NAN;
    const double fu = u - i, fv = v - j;
    auto z = [&](int a, int b) { return double(z_[static_cast<size_t>(b) * w_ + a]); };
    const double r = (1 - fv) * ((1 - fu) * z(i, j) + fu * z(i + 1, j)) +
                     fv * ((1 - fu) * z(i, j + 1) + fu * z(i + 1, j + 1));
    return r < -9000 ? NAN : r;  // a nodata corner
  }

 private:
  double gt_[6] = {};
  int w_ = 0, h_ = 0;
  std::vector<float> z_;
};

TEST_F(SoundingsCli, TheSoundingsIngestIntegratesLieOnTheTrueTerrain) {
  const auto ingest =
      Strata("ingest " + Log() + " --store " + Path("store") + " --poses " + Poses());
  ASSERT_EQ(ingest.exit_code, 0) << ingest.out;
  std::smatch m;
  ASSERT_TRUE(std::regex_search(ingest.out, m, std::regex("beams: ([0-9]+) kept"))) << ingest.out;
  const std::string kept = m[1];  // the points ingest integrated

  const auto r =
      Strata("export soundings " + Log() + " --poses " + Poses() + " --out " + Path("pts.xyz"));
  ASSERT_EQ(r.exit_code, 0) << r.out;
  EXPECT_EQ(r.out.substr(0, r.out.find(' ')), kept) << r.out << ingest.out;
  EXPECT_NE(r.out.find("EPSG:32629"), std::string::npos) << r.out;
  UtmTerrain terrain(Path("sim/truth/terrain.tif"));
  ASSERT_TRUE(terrain.ok());
  std::ifstream f(Path("pts.xyz"));
  std::vector<double> dz;
  std::vector<double> first;
  double x, y, z;
  size_t lines = 0;
  while (f >> x >> y >> z) {
    if (lines++ == 0) first = {x, y, z};
    const double t = terrain.At(x, y);
    if (std::isfinite(t)) dz.push_back(std::fabs(z - t));
  }
  EXPECT_EQ(std::to_string(lines), kept);
  ASSERT_GT(dz.size(), lines * 9 / 10);
  std::sort(dz.begin(), dz.end());
  // Range noise and a few outliers; a frame, datum or CRS mistake would be metres.
  EXPECT_LT(dz[dz.size() / 2], 0.05);
  EXPECT_LT(dz[dz.size() * 9 / 10], 0.2);

  // The binary format (GMT -bi3d) holds the same soundings.
  const auto b = Strata("export soundings " + Log() + " --poses " + Poses() +
                        " --format bin --out " + Path("pts.bin"));
  ASSERT_EQ(b.exit_code, 0) << b.out;
  EXPECT_EQ(fs::file_size(Path("pts.bin")), lines * 3 * sizeof(double));
  std::ifstream bin(Path("pts.bin"), std::ios::binary);
  double p[3];
  bin.read(reinterpret_cast<char*>(p), sizeof p);
  ASSERT_EQ(first.size(), 3u);
  for (int k = 0; k < 3; ++k) EXPECT_NEAR(p[k], first[k], 6e-4);

  // The COG of the same store against the truth (strata eval dem).
  ASSERT_EQ(Strata("export dem --store " + Path("store") + " --out " + Path("site.tif")).exit_code,
            0);
  const auto e =
      Strata("eval dem " + Path("site.tif") + " --truth " + Path("sim/truth") + " --json");
  ASSERT_EQ(e.exit_code, 0) << e.out;
  const auto j = nlohmann::json::parse(e.out);
  EXPECT_GT(j["compared_cells"].get<int>(), 5000);
  EXPECT_EQ(j["crs"], "EPSG:32629");
  EXPECT_LT(j["dems"][0]["p95_abs_m"].get<double>(), 0.175);
  EXPECT_LT(std::fabs(j["dems"][0]["mean_m"].get<double>()), 0.02);
  // A grid of another shape is refused, naming it.
  const auto other = Strata("eval dem " + Path("site.tif") + " " + Path("sim/truth/terrain.tif") +
                            " --truth " + Path("sim/truth"));
  EXPECT_EQ(other.exit_code, 1);
  EXPECT_NE(other.out.find("terrain.tif is not on the grid"), std::string::npos) << other.out;
}

TEST_F(SoundingsCli, BadInputIsAClearErrorAndNoFile) {
  EXPECT_EQ(Strata("export soundings --help").exit_code, 0);
  EXPECT_EQ(Strata("eval dem --help").exit_code, 0);
  const std::string out = " --out " + Path("bad.xyz");
  // Missing files: usage errors naming them.
  const auto missing =
      Strata("export soundings " + Path("none.slog") + " --poses " + Poses() + out);
  EXPECT_EQ(missing.exit_code, 2);
  EXPECT_NE(missing.out.find("none.slog"), std::string::npos) << missing.out;
  EXPECT_EQ(Strata("export soundings " + Log() + out).exit_code, 2);  // no --poses
  EXPECT_EQ(
      Strata("export soundings " + Log() + " --poses " + Poses() + " --format las" + out).exit_code,
      2);
  // A trajectory of other times: a data error, and the output is not left behind.
  std::vector<std::string> lines;
  {
    std::ifstream in(Poses());
    for (std::string l; std::getline(in, l);) lines.push_back(l);
  }
  ASSERT_GT(lines.size(), 100u);
  {
    std::ofstream shifted(Path("later.tum"));
    for (const auto& l : lines) {
      std::istringstream s(l);
      double t;
      std::string rest;
      s >> t;
      std::getline(s, rest);
      shifted << std::fixed << t + 86400 << rest << "\n";
    }
  }
  const auto later = Strata("export soundings " + Log() + " --poses " + Path("later.tum") + out);
  EXPECT_EQ(later.exit_code, 1);
  EXPECT_NE(later.out.find("strata: error:"), std::string::npos) << later.out;
  EXPECT_NE(later.out.find("gives a pose to none of the"), std::string::npos) << later.out;
  EXPECT_FALSE(fs::exists(Path("bad.xyz")));
  // Half the log covered: the rest is left out with a warning.
  {
    std::ofstream half(Path("half.tum"));
    for (size_t k = 0; k < lines.size() / 2; ++k) half << lines[k] << "\n";
  }
  const auto part = Strata("export soundings " + Log() + " --poses " + Path("half.tum") + out);
  EXPECT_EQ(part.exit_code, 0) << part.out;
  EXPECT_NE(part.out.find("warning:"), std::string::npos) << part.out;
  EXPECT_NE(part.out.find("have no pose"), std::string::npos) << part.out;
  // A bad trajectory line is named; an unwritable output is a data error.
  std::ofstream(Path("bad.tum")) << "1 0 0 0 0 0 0 1\n2 0 0 zero 0 0 0 1\n";
  const auto bad = Strata("export soundings " + Log() + " --poses " + Path("bad.tum") + out);
  EXPECT_EQ(bad.exit_code, 1);
  EXPECT_NE(bad.out.find(Path("bad.tum") + ":2"), std::string::npos) << bad.out;
  const auto unwritable = Strata("export soundings " + Log() + " --poses " + Poses() + " --out " +
                                 Path("no/such/dir/x.xyz"));
  EXPECT_EQ(unwritable.exit_code, 1);
  EXPECT_NE(unwritable.out.find("cannot create"), std::string::npos) << unwritable.out;
  // eval dem: a truth directory without site.json.
  const auto no_site = Strata("eval dem " + Path("half.tum") + " --truth " + dir_.string());
  EXPECT_EQ(no_site.exit_code, 1);
  EXPECT_NE(no_site.out.find("site.json"), std::string::npos) << no_site.out;
}

}  // namespace
