// `strata eval dem`: DEM grids against the simulator's true terrain, on the same cells.
#include <gdal_priv.h>
#include <ogr_spatialref.h>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <memory>
#include <nlohmann/json.hpp>
#include <string>
#include <vector>

#include "commands.h"
#include "strata/mapping/site_frame.h"
#include "strata/sim/truth_io.h"

namespace strata::apps {
namespace {

namespace fs = std::filesystem;

struct DemEvalOptions {
  std::vector<std::string> dems;
  std::string truth_dir, terrain = "terrain_local.tif";
  bool json = false;
};

struct GdalClose {
  void operator()(GDALDataset* d) const { GDALClose(d); }
};

/// Band 1 of one DEM, NaN where nodata.
struct Grid {
  std::string path;
  int width = 0, height = 0;
  double gt[6] = {};
  OGRSpatialReference srs;  ///< empty if the file has none
  std::vector<float> z;
};

Grid ReadGrid(const std::string& path) {
  Grid g;
  g.path = path;
  std::unique_ptr<GDALDataset, GdalClose> ds(
      GDALDataset::Open(path.c_str(), GDAL_OF_RASTER | GDAL_OF_READONLY));
  if (!ds) throw DataError("cannot open DEM " + path);
  if (ds->GetGeoTransform(g.gt) != CE_None || g.gt[2] != 0 || g.gt[4] != 0 || g.gt[1] <= 0 ||
      g.gt[5] >= 0)
    throw DataError(path + ": no north-up geotransform");
  if (const OGRSpatialReference* s = ds->GetSpatialRef()) g.srs = *s;
  g.width = ds->GetRasterXSize(), g.height = ds->GetRasterYSize();
  g.z.resize(static_cast<size_t>(g.width) * g.height);
  GDALRasterBand* band = ds->GetRasterBand(1);
  if (band->RasterIO(GF_Read, 0, 0, g.width, g.height, g.z.data(), g.width, g.height, GDT_Float32,
                     0, 0, nullptr) != CE_None)
    throw DataError("cannot read " + path);
  int has_nodata = 0;
  const double nodata = band->GetNoDataValue(&has_nodata);
  if (has_nodata)
    for (float& v : g.z)
      if (v == static_cast<float>(nodata)) v = NAN;
  return g;
}

struct Stats {
  uint64_t valid = 0;  ///< cells with a value in this DEM
  std::vector<double> err;
  double rms = 0, mean = 0, median = 0, p95 = 0, max = 0;
  uint64_t over_half_m = 0;
};

void Summarize(Stats& s) {
  if (s.err.empty()) return;
  double s1 = 0, s2 = 0;
  for (double e : s.err) s1 += e, s2 += e * e;
  const double n = static_cast<double>(s.err.size());
  s.mean = s1 / n, s.rms = std::sqrt(s2 / n);
  for (double& e : s.err) e = std::fabs(e);
  std::sort(s.err.begin(), s.err.end());
  s.median = s.err[s.err.size() / 2];
  s.p95 = s.err[s.err.size() * 95 / 100];
  s.max = s.err.back();
  s.over_half_m = s.err.end() - std::upper_bound(s.err.begin(), s.err.end(), 0.5);
}

void RunDemEval(const DemEvalOptions& o) {
  GDALAllRegister();
  const fs::path dir(o.truth_dir);
  nlohmann::json site;
  {
    std::ifstream f(dir / "site.json");
    if (!f) throw DataError("cannot read " + (dir / "site.json").string());
    try {
      site = nlohmann::json::parse(f);
    } catch (const nlohmann::json::exception& e) {
      throw DataError((dir / "site.json").string() + ": " + e.what());
    }
  }
  const auto& og = site.value("origin", nlohmann::json::object());
  if (!og.contains("lat_deg") || !og.contains("lon_deg") || !og.contains("h_m"))
    throw DataError((dir / "site.json").string() + ": no origin {lat_deg, lon_deg, h_m}");
  const mapping::Geodetic origin{og["lat_deg"].get<double>(), og["lon_deg"].get<double>(),
                                 og["h_m"].get<double>()};
  const mapping::SiteFrame frame(origin);
  const std::string terrain_path = (dir / o.terrain).string();
  const auto truth = Unwrap(sim::ReadTerrainLocal(terrain_path));

  std::vector<Grid> grids;
  for (const auto& p : o.dems) grids.push_back(ReadGrid(p));
  const Grid* ref = nullptr;  // the first DEM with a CRS
  for (const auto& g : grids)
    if (!g.srs.IsEmpty() && !ref) ref = &g;
  if (!ref) throw DataError("none of the DEMs has a CRS");
  const Grid& g0 = grids.front();
  for (const auto& g : grids) {
    bool same = g.width == g0.width && g.height == g0.height;
    for (int k = 0; k < 6; ++k) same = same && std::fabs(g.gt[k] - g0.gt[k]) <= 1e-3 * g0.gt[1];
    if (!same)
      throw DataError(g.path + " is not on the grid of " + g0.path +
                      " (same size, origin and cell size needed)");
    if (!g.srs.IsEmpty() && !g.srs.IsSame(&ref->srs))
      throw DataError(g.path + " is not in the CRS of " + ref->path);
  }
  OGRSpatialReference geo, proj(ref->srs);
  geo.importFromEPSG(4326);
  geo.SetAxisMappingStrategy(OAMS_TRADITIONAL_GIS_ORDER);
  proj.SetAxisMappingStrategy(OAMS_TRADITIONAL_GIS_ORDER);
  std::unique_ptr<OGRCoordinateTransformation> to_geo(
      OGRCreateCoordinateTransformation(&proj, &geo));
  if (!to_geo) throw DataError("no transformation from the DEMs' CRS to WGS84");

  // Cells every DEM has and the truth covers: centre -> lon/lat -> site map ENU (as the
  // COG's cells were sampled) -> the true terrain's bilinear height there.
  std::vector<Stats> stats(grids.size());
  uint64_t common = 0, outside = 0;
  const double x_max = truth.x0() + (truth.nx() - 1) * truth.cell();
  const double y_max = truth.y0() + (truth.ny() - 1) * truth.cell();
  std::vector<double> xs, ys, zs;
  std::vector<int> cols;
  for (int r = 0; r < g0.height; ++r) {
    xs.clear(), ys.clear(), cols.clear();
    for (int c = 0; c < g0.width; ++c) {
      const size_t k = static_cast<size_t>(r) * g0.width + c;
      bool all = true;
      for (size_t d = 0; d < grids.size(); ++d) {
        const bool valid = std::isfinite(grids[d].z[k]);
        stats[d].valid += valid;
        all = all && valid;
      }
      if (!all) continue;
      cols.push_back(c);
      xs.push_back(g0.gt[0] + (c + 0.5) * g0.gt[1]);
      ys.push_back(g0.gt[3] + (r + 0.5) * g0.gt[5]);
    }
    if (cols.empty()) continue;
    zs.assign(cols.size(), 0.0);
    if (!to_geo->Transform(cols.size(), xs.data(), ys.data(), zs.data()))
      throw DataError("transform of the DEM's cell centres to WGS84 failed");
    for (size_t i = 0; i < cols.size(); ++i) {
      const Eigen::Vector3d p = frame.ToEnu({ys[i], xs[i], origin.height_m});
      if (p.x() < truth.x0() || p.x() > x_max || p.y() < truth.y0() || p.y() > y_max) {
        ++outside;
        continue;
      }
      ++common;
      const double t = truth.Height(p.x(), p.y());
      const size_t k = static_cast<size_t>(r) * g0.width + cols[i];
      for (size_t d = 0; d < grids.size(); ++d) stats[d].err.push_back(grids[d].z[k] - t);
    }
  }
  if (common == 0) throw DataError("the DEMs have no cell in common that the truth covers");
  for (auto& s : stats) Summarize(s);
  const char* auth = ref->srs.GetAuthorityCode(nullptr);
  const std::string crs =
      auth ? std::string(ref->srs.GetAuthorityName(nullptr)) + ":" + auth : "(WKT)";
  if (o.json) {
    nlohmann::ordered_json j = {{"truth", terrain_path},
                                {"crs", crs},
                                {"cell_m", g0.gt[1]},
                                {"width", g0.width},
                                {"height", g0.height},
                                {"compared_cells", common},
                                {"common_outside_truth", outside},
                                {"dems", nlohmann::ordered_json::array()}};
    for (size_t d = 0; d < grids.size(); ++d) {
      const auto& s = stats[d];
      j["dems"].push_back({{"path", grids[d].path},
                           {"valid_cells", s.valid},
                           {"rms_m", s.rms},
                           {"mean_m", s.mean},
                           {"median_abs_m", s.median},
                           {"p95_abs_m", s.p95},
                           {"max_abs_m", s.max},
                           {"over_0_5_m", s.over_half_m}});
    }
    std::printf("%s\n", j.dump(2).c_str());
    return;
  }
  std::printf("truth %s; %d x %d cells of %.3f m in %s\n", terrain_path.c_str(), g0.width,
              g0.height, g0.gt[1], crs.c_str());
  std::printf("compared on %llu cells every DEM has and the truth covers (%llu outside it)\n",
              (unsigned long long)common, (unsigned long long)outside);
  std::printf("%-40s %12s %9s %9s %9s %9s %9s %8s\n", "dem", "valid cells", "RMS m", "mean m",
              "median m", "p95 m", "max m", ">0.5 m");
  for (size_t d = 0; d < grids.size(); ++d) {
    const auto& s = stats[d];
    std::printf("%-40s %12llu %9.4f %9.4f %9.4f %9.4f %9.3f %8llu\n", grids[d].path.c_str(),
                (unsigned long long)s.valid, s.rms, s.mean, s.median, s.p95, s.max,
                (unsigned long long)s.over_half_m);
  }
}

}  // namespace

void AddDemEvalCommand(CLI::App* eval) {
  auto o = std::make_shared<DemEvalOptions>();
  auto* cmd = eval->add_subcommand(
      "dem",
      "DEM grids (GeoTIFF or any GDAL raster, band 1, on one grid) against the simulator's\n"
      "true terrain, over the cells every DEM has and the truth covers: each cell centre\n"
      "through WGS84 into the site's map frame, the truth's bilinear height there; RMS,\n"
      "mean (DEM - truth), median, p95 and max of |error| per DEM. A DEM without a CRS is\n"
      "taken to be in the others' CRS.");
  cmd->add_option("DEM", o->dems, "DEM files (e.g. strata export dem's COG)")
      ->required()
      ->check(CLI::ExistingFile);
  cmd->add_option("--truth", o->truth_dir,
                  "the simulator's truth directory (site.json, terrain_local.tif)")
      ->required()
      ->check(CLI::ExistingDirectory);
  cmd->add_option("--terrain", o->terrain, "the true terrain in it (local grid)")
      ->capture_default_str();
  cmd->add_flag("--json", o->json, "print the report as one JSON object");
  cmd->callback([o] { RunDemEval(*o); });
}

}  // namespace strata::apps
