// Cut/fill volumes on analytic height grids, polygons from GeoJSON.
#include "strata/mapping/volumes.h"

#include <gtest/gtest.h>
#include <unistd.h>

#include <cmath>
#include <cstdio>
#include <filesystem>
#include <fstream>

namespace strata::mapping {
namespace {

Heightmap Flat(int n, float z, float w = 16) {
  Heightmap h;
  h.i0 = h.j0 = -n / 2;
  h.nx = h.ny = n;
  h.cell_m = 0.1;
  h.z_m.assign(static_cast<size_t>(n) * n, z);
  h.weight.assign(h.z_m.size(), w);
  return h;
}

TEST(Volumes, ABoxDugOneMetreDeepIsItsVolume) {
  const Heightmap a = Flat(200, -5.0f);  // 20 m x 20 m
  Heightmap b = a;
  for (int j = 50; j < 150; ++j)  // a 10 m x 10 m box, 1 m down
    for (int i = 50; i < 150; ++i) b.z_m[static_cast<size_t>(j) * 200 + i] = -6.0f;
  b.z_m[0] = NAN;  // a cell seen only before: not counted
  const VolumeReport r = ComputeVolumes(a, b);
  EXPECT_EQ(r.cells, 200 * 200 - 1);
  EXPECT_NEAR(r.cut_m3, 100.0, 1e-3);
  EXPECT_NEAR(r.cut_area_m2, 100.0, 1e-6);
  EXPECT_NEAR(r.fill_m3, 0.0, 1e-9);
  EXPECT_NEAR(r.net_m3, -100.0, 1e-3);
  EXPECT_NEAR(r.max_lowering_m, 1.0, 1e-6);
  EXPECT_GT(r.net_sigma_m3, 0);
  // Changes within the level of detection count in net only: +1 cm everywhere with
  // sigma 0.05 / 4 per surface is below 1.96 x 0.0177.
  Heightmap c = a;
  for (float& z : c.z_m) z += 0.01f;
  const VolumeReport s = ComputeVolumes(a, c);
  EXPECT_NEAR(s.fill_m3, 0.0, 1e-9);
  EXPECT_NEAR(s.net_m3, 0.01 * 400, 1e-2);
}

TEST(Volumes, PolygonsFromGeoJsonRestrictTheVolume) {
  const SiteFrame frame({40.7, -8.1, 52.0});
  // A square from (0, 0) to (5, 5) m in the map frame, as WGS84 lon/lat.
  auto ll = [&](double x, double y) {
    const Geodetic g = frame.ToGeodetic({x, y, 0});
    char b[64];
    std::snprintf(b, sizeof b, "[%.10f,%.10f]", g.lon_deg, g.lat_deg);
    return std::string(b);
  };
  const std::string path = ::testing::TempDir() + "/square-" + std::to_string(getpid()) + ".json";
  std::ofstream(path) << R"({"type":"FeatureCollection","features":[{"type":"Feature",)"
                      << R"("properties":{},"geometry":{"type":"Polygon","coordinates":[[)"
                      << ll(0, 0) << "," << ll(5, 0) << "," << ll(5, 5) << "," << ll(0, 5) << ","
                      << ll(0, 0) << "]]}}]}";
  auto polys = ReadGeoJsonPolygons(path, frame);
  ASSERT_TRUE(polys.ok()) << polys.error().message;
  ASSERT_EQ(polys->size(), 1u);
  EXPECT_EQ((*polys)[0].ring.size(), 4u);
  const Heightmap a = Flat(200, -5.0f);
  Heightmap b = Flat(200, -6.0f);  // everything 1 m down
  VolumeOptions o;
  o.polygons = &*polys;
  const VolumeReport r = ComputeVolumes(a, b, o);
  // Cell centres (multiples of 0.1 m) inside the square: 50 x 50, give or take an edge row.
  EXPECT_NEAR(r.area_m2, 25.0, 0.6);
  EXPECT_NEAR(r.cut_m3, r.area_m2 * 1.0, 1e-3);
  std::ofstream(path) << R"({"type":"Point","coordinates":[0,0]})";
  auto bad = ReadGeoJsonPolygons(path, frame);
  ASSERT_FALSE(bad.ok());
  EXPECT_NE(bad.error().message.find(path), std::string::npos);
  std::filesystem::remove(path);
}

}  // namespace
}  // namespace strata::mapping
