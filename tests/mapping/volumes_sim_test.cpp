// Cut/fill volumes on the simulator's excavation: the removed volume between the two
// surveys' versions against the simulator's true removed volume.
#include <gtest/gtest.h>
#include <unistd.h>

#include <algorithm>
#include <cmath>
#include <filesystem>

#include <gdal.h>
#include <ogr_srs_api.h>

#include "integrate_log.h"
#include "strata/ingest/log_reader.h"
#include "strata/ingest/pose_trajectory.h"
#include "strata/ingest/scan_prep.h"
#include "strata/mapping/dem_pyramid.h"
#include "strata/mapping/heightmap.h"
#include "strata/mapping/volumes.h"
#include "strata/sim/simulator.h"
#include "strata/sim/truth_io.h"

namespace strata::mapping {
namespace {

namespace fs = std::filesystem;

TEST(VolumesSim, ExcavatedVolumeMatchesTheTruth) {
  const fs::path dir = fs::temp_directory_path() / ("strata-vol-" + std::to_string(getpid()));
  sim::SimOptions c;
  ASSERT_TRUE(sim::ScenarioConfig("excavation", c));
  auto sum = sim::Simulate(c, dir.string());
  ASSERT_TRUE(sum.ok());
  auto traj = ingest::PoseTrajectory::ReadTum((dir / "truth/trajectory.tum").string());
  auto before = sim::ReadTerrainLocal((dir / "truth/terrain_local_before.tif").string());
  auto after = sim::ReadTerrainLocal((dir / "truth/terrain_local_after.tif").string());
  ASSERT_TRUE(traj.ok() && before.ok() && after.ok());
  TsdfVolume volume;
  // The site surveyed three times before the dig (heavy surfaces, as in a mine surveyed
  // every week), once after it.
  for (int pass = 0; pass < 3; ++pass) IntegrateLog(dir / "survey_1.slog", *traj, volume);
  Heightmap a = ProductSurface(volume);
  IntegrateLog(dir / "survey_2.slog", *traj, volume);
  Heightmap b = ProductSurface(volume);
  const VolumeReport r = ComputeVolumes(a, b);
  // The truth over the same cells, and over every cell of the dig.
  double true_common = 0, true_all = 0;
  int dig_cells = 0, dig_common = 0, dig_a = 0, dig_b = 0, nf = 0;
  double ea = 0, eb = 0, eb_floor = 0;
  for (int j = 0; j < b.ny; ++j) {
    for (int i = 0; i < b.nx; ++i) {
      const double x = b.x(i), y = b.y(j);
      const double cut = before->Height(x, y) - after->Height(x, y);
      if (!(cut > 0.01)) continue;
      ++dig_cells;
      true_all += cut * r.cell_area_m2;
      const int ia = b.i0 + i - a.i0, ja = b.j0 + j - a.j0;
      const bool in_a = ia >= 0 && ja >= 0 && ia < a.nx && ja < a.ny &&
                        !std::isnan(a.z_m[static_cast<size_t>(ja) * a.nx + ia]);
      dig_a += in_a;
      if (in_a) ea += a.z_m[static_cast<size_t>(ja) * a.nx + ia] - before->Height(x, y);
      if (!std::isnan(b.at(i, j))) eb += b.at(i, j) - after->Height(x, y);
      if (!std::isnan(b.at(i, j)) && cut > 1.9) eb_floor += b.at(i, j) - after->Height(x, y), ++nf;
      dig_b += !std::isnan(b.at(i, j));
      if (in_a && !std::isnan(b.at(i, j))) {
        ++dig_common;
        true_common += cut * r.cell_area_m2;
      }
    }
  }
  std::printf(
      "excavation: true %.2f m^3 (grid %.2f); cut %.2f, fill %.2f, net %.2f m^3; dig cells %d, "
      "observed in both %d (true volume there %.2f)\n",
      sum->removed_volume_m3, true_all, r.cut_m3, r.fill_m3, r.net_m3, dig_cells, dig_common,
      true_common);
  std::printf(
      "dig cells observed before %d, after %d; mean error before %.3f m, after %.3f m, on the new "
      "floor %.3f m\n",
      dig_a, dig_b, ea / dig_a, eb / dig_b, eb_floor / nf);
  // The target: within 3 %. Measured -1.3 % (cut) and -1.8 % (net) since solid
  // voxels measured well in front of a new surface are eroded inside the truncation band
  // too (before: -3.7 % / -4.1 %, the trench walls 6 cm high; BENCHMARKS.md).
  EXPECT_NEAR(r.cut_m3, sum->removed_volume_m3, 0.03 * sum->removed_volume_m3);
  EXPECT_NEAR(-r.net_m3, sum->removed_volume_m3, 0.03 * sum->removed_volume_m3);
  EXPECT_LT(r.fill_m3, 0.02 * sum->removed_volume_m3);  // nothing was added
  fs::remove_all(dir);
}

TEST(DemSim, ExportedCogMatchesTheTrueTerrain) {
  const fs::path dir = fs::temp_directory_path() / ("strata-cog-" + std::to_string(getpid()));
  sim::SimOptions c;
  ASSERT_TRUE(sim::ScenarioConfig("small", c));
  ASSERT_TRUE(sim::Simulate(c, dir.string()).ok());
  auto traj = ingest::PoseTrajectory::ReadTum((dir / "truth/trajectory.tum").string());
  auto terrain = sim::ReadTerrainLocal((dir / "truth/terrain_local.tif").string());
  ASSERT_TRUE(traj.ok() && terrain.ok());
  TsdfVolume volume;
  IntegrateLog(dir / "survey.slog", *traj, volume);
  const SiteFrame frame({c.origin_lat_deg, c.origin_lon_deg, c.origin_h_m});
  const std::string cog = (dir / "site.tif").string();
  auto ex = ExportDemCog(ProductSurface(volume), frame, "EPSG:32629", "origin height", cog);
  ASSERT_TRUE(ex.ok()) << ex.error().message;
  GDALAllRegister();
  GDALDatasetH ds = GDALOpen(cog.c_str(), GA_ReadOnly);
  ASSERT_NE(ds, nullptr);
  double gt[6];
  ASSERT_EQ(GDALGetGeoTransform(ds, gt), CE_None);
  EXPECT_NEAR(gt[1], 0.1, 1e-9);
  EXPECT_NEAR(gt[5], -0.1, 1e-9);
  EXPECT_NEAR(std::remainder(gt[0], 0.1), 0.0, 1e-6);  // aligned to the cell size
  EXPECT_EQ(GDALGetRasterCount(ds), 3);
  OGRSpatialReferenceH srs = OSRNewSpatialReference(GDALGetProjectionRef(ds));
  EXPECT_STREQ(OSRGetAuthorityCode(srs, nullptr), "32629");
  EXPECT_GT(GDALGetOverviewCount(GDALGetRasterBand(ds, 1)), 0);
  const int w = GDALGetRasterXSize(ds), hgt = GDALGetRasterYSize(ds);
  std::vector<float> z(static_cast<size_t>(w) * hgt);
  ASSERT_EQ(GDALRasterIO(GDALGetRasterBand(ds, 1), GF_Read, 0, 0, w, hgt, z.data(), w, hgt,
                         GDT_Float32, 0, 0),
            CE_None);
  // Against the truth at each cell centre: UTM -> lon/lat -> site frame.
  OGRSpatialReferenceH geo = OSRNewSpatialReference(nullptr);
  OSRImportFromEPSG(geo, 4326);
  OSRSetAxisMappingStrategy(geo, OAMS_TRADITIONAL_GIS_ORDER);
  OSRSetAxisMappingStrategy(srs, OAMS_TRADITIONAL_GIS_ORDER);
  OGRCoordinateTransformationH t = OCTNewCoordinateTransformation(srs, geo);
  std::vector<double> errs;
  for (int r = 0; r < hgt; r += 2) {
    for (int col = 0; col < w; col += 2) {
      const float v = z[static_cast<size_t>(r) * w + col];
      if (v == -9999.0f) continue;
      double x = gt[0] + (col + 0.5) * gt[1], y = gt[3] + (r + 0.5) * gt[5], zz = 0;
      ASSERT_TRUE(OCTTransform(t, 1, &x, &y, &zz));
      const Eigen::Vector3d p = frame.ToEnu({y, x, c.origin_h_m});
      errs.push_back(std::fabs(v - terrain->Height(p.x(), p.y())));
    }
  }
  OCTDestroyCoordinateTransformation(t);
  OSRDestroySpatialReference(geo);
  OSRDestroySpatialReference(srs);
  GDALClose(ds);
  ASSERT_GT(errs.size(), 5000u);
  double s2 = 0;
  for (double e : errs) s2 += e * e;
  std::sort(errs.begin(), errs.end());
  const double rms = std::sqrt(s2 / errs.size()), p95 = errs[errs.size() * 95 / 100];
  const double gross = double(errs.end() - std::upper_bound(errs.begin(), errs.end(), 0.5));
  std::printf("COG vs truth: %zu cells, RMS %.4f m, p95 %.4f m, max %.3f m, %.2f %% over 0.5 m\n",
              errs.size(), rms, p95, errs.back(), 100 * gross / errs.size());
  // IHO S-44 Exclusive Order at 12 m (0.175 m, as the TSDF's own target) for the p95.
  EXPECT_LT(p95, 0.175);
  // The RMS is dominated by the few cells over 0.5 m (outlier clusters at the survey's
  // edges, where too few neighbours vote them out; BENCHMARKS.md).
  EXPECT_LT(gross / errs.size(), 0.01);
  EXPECT_LT(rms, 0.2);
  fs::remove_all(dir);
}

}  // namespace
}  // namespace strata::mapping
