// DEM grids against the true terrain, on the same cells (strata eval dem).
#include "strata/mapping/dem_evaluation.h"

#include <gdal_priv.h>
#include <ogr_spatialref.h>

#include <algorithm>
#include <cmath>
#include <memory>
#include <mutex>

namespace strata::mapping {
namespace {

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

Result<Grid> ReadGrid(const std::string& path) {
  Grid g;
  g.path = path;
  std::unique_ptr<GDALDataset, GdalClose> ds(
      GDALDataset::Open(path.c_str(), GDAL_OF_RASTER | GDAL_OF_READONLY));
  if (!ds) return MakeError(ErrorCode::kIo, "cannot open DEM " + path);
  if (ds->GetGeoTransform(g.gt) != CE_None || g.gt[2] != 0 || g.gt[4] != 0 || g.gt[1] <= 0 ||
      g.gt[5] >= 0)
    return MakeError(ErrorCode::kInvalidArgument, path + ": no north-up geotransform");
  if (const OGRSpatialReference* s = ds->GetSpatialRef()) g.srs = *s;
  g.width = ds->GetRasterXSize(), g.height = ds->GetRasterYSize();
  g.z.resize(static_cast<size_t>(g.width) * g.height);
  GDALRasterBand* band = ds->GetRasterBand(1);
  if (band->RasterIO(GF_Read, 0, 0, g.width, g.height, g.z.data(), g.width, g.height, GDT_Float32,
                     0, 0, nullptr) != CE_None)
    return MakeError(ErrorCode::kIo, "cannot read " + path);
  int has_nodata = 0;
  const double nodata = band->GetNoDataValue(&has_nodata);
  if (has_nodata)
    for (float& v : g.z)
      if (v == static_cast<float>(nodata)) v = NAN;
  return g;
}

/// The first DEM with a CRS, once every DEM is on the grid of the first and in that CRS
/// (or has none).
Result<const Grid*> CheckGrids(const std::vector<Grid>& grids) {
  const Grid* ref = nullptr;  // the first DEM with a CRS
  for (const auto& g : grids)
    if (!g.srs.IsEmpty() && !ref) ref = &g;
  if (!ref) return MakeError(ErrorCode::kInvalidArgument, "none of the DEMs has a CRS");
  const Grid& g0 = grids.front();
  for (const auto& g : grids) {
    bool same = g.width == g0.width && g.height == g0.height;
    for (int k = 0; k < 6; ++k) same = same && std::fabs(g.gt[k] - g0.gt[k]) <= 1e-3 * g0.gt[1];
    if (!same)
      return MakeError(ErrorCode::kInvalidArgument,
                       g.path + " is not on the grid of " + g0.path +
                           " (same size, origin and cell size needed)");
    if (!g.srs.IsEmpty() && !g.srs.IsSame(&ref->srs))
      return MakeError(ErrorCode::kInvalidArgument, g.path + " is not in the CRS of " + ref->path);
  }
  return ref;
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

/// The errors per DEM on the cells every DEM has and the truth covers: centre -> lon/lat ->
/// site map ENU (as the COG's cells were sampled) -> the true terrain's height there. Counts
/// the compared cells into `common`, those outside the truth into `outside`.
Result<void> Compare(const std::vector<Grid>& grids, OGRCoordinateTransformation& to_geo,
                     const DemTruth& truth, const SiteFrame& frame, std::vector<Stats>& stats,
                     uint64_t& common, uint64_t& outside) {
  const Geodetic& origin = frame.origin();
  const Grid& g0 = grids.front();
  const double x_max = truth.x0_m + (truth.nx - 1) * truth.cell_m;
  const double y_max = truth.y0_m + (truth.ny - 1) * truth.cell_m;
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
    if (!to_geo.Transform(cols.size(), xs.data(), ys.data(), zs.data()))
      return MakeError(ErrorCode::kInternal, "transform of the DEM's cell centres to WGS84 failed");
    for (size_t i = 0; i < cols.size(); ++i) {
      const Eigen::Vector3d p = frame.ToEnu({ys[i], xs[i], origin.height_m});
      if (p.x() < truth.x0_m || p.x() > x_max || p.y() < truth.y0_m || p.y() > y_max) {
        ++outside;
        continue;
      }
      ++common;
      const double t = truth.height(p.x(), p.y());
      const size_t k = static_cast<size_t>(r) * g0.width + cols[i];
      for (size_t d = 0; d < grids.size(); ++d) stats[d].err.push_back(grids[d].z[k] - t);
    }
  }
  return {};
}

}  // namespace

Result<DemEvaluation> EvaluateDems(const std::vector<std::string>& dem_paths, const DemTruth& truth,
                                   const SiteFrame& frame) {
  static std::once_flag once;
  std::call_once(once, [] { GDALAllRegister(); });
  std::vector<Grid> grids;
  for (const auto& p : dem_paths) {
    auto g = ReadGrid(p);
    if (!g) return g.error();
    grids.push_back(std::move(g).value());
  }
  const auto checked = CheckGrids(grids);
  if (!checked) return checked.error();
  const Grid& ref = **checked;
  const Grid& g0 = grids.front();
  OGRSpatialReference geo, proj(ref.srs);
  geo.importFromEPSG(4326);
  geo.SetAxisMappingStrategy(OAMS_TRADITIONAL_GIS_ORDER);
  proj.SetAxisMappingStrategy(OAMS_TRADITIONAL_GIS_ORDER);
  std::unique_ptr<OGRCoordinateTransformation> to_geo(
      OGRCreateCoordinateTransformation(&proj, &geo));
  if (!to_geo)
    return MakeError(ErrorCode::kUnsupported, "no transformation from the DEMs' CRS to WGS84");

  std::vector<Stats> stats(grids.size());
  DemEvaluation report;
  const auto compared =
      Compare(grids, *to_geo, truth, frame, stats, report.compared_cells, report.outside_truth);
  if (!compared) return compared.error();
  if (report.compared_cells == 0)
    return MakeError(ErrorCode::kInvalidArgument,
                     "the DEMs have no cell in common that the truth covers");
  for (auto& s : stats) Summarize(s);
  const char* auth = ref.srs.GetAuthorityCode(nullptr);
  report.crs = auth ? std::string(ref.srs.GetAuthorityName(nullptr)) + ":" + auth : "(WKT)";
  report.cell_m = g0.gt[1];
  report.width = g0.width, report.height = g0.height;
  for (size_t d = 0; d < grids.size(); ++d) {
    const auto& s = stats[d];
    report.dems.push_back(
        {grids[d].path, s.valid, s.rms, s.mean, s.median, s.p95, s.max, s.over_half_m});
  }
  return report;
}

}  // namespace strata::mapping
