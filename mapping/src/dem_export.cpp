// The site DEM as a Cloud Optimized GeoTIFF in the site's projected CRS (GDAL).
#include <cpl_string.h>
#include <gdal.h>
#include <ogr_srs_api.h>

#include <cmath>
#include <memory>
#include <mutex>
#include <vector>

#include "strata/mapping/dem_pyramid.h"

namespace strata::mapping {
namespace {

struct CloseDataset {
  void operator()(void* ds) const {
    if (ds) GDALClose(ds);
  }
};
using Dataset = std::unique_ptr<void, CloseDataset>;

Error GdalError(const std::string& what) {
  const char* m = CPLGetLastErrorMsg();
  return Error{ErrorCode::kInternal, "GDAL: " + what + (m && *m ? std::string(": ") + m : "")};
}

}  // namespace

Result<DemExport> ExportDemCog(const Heightmap& h, const SiteFrame& frame, const std::string& crs,
                               const std::string& vertical_datum, const std::string& path,
                               const DemOptions& config) {
  if (std::string why; !config.IsValid(&why))
    return MakeError(ErrorCode::kInvalidArgument, "dem config: " + why);
  static std::once_flag once;
  std::call_once(once, [] { GDALAllRegister(); });
  if (h.nx == 0) return MakeError(ErrorCode::kInvalidArgument, "the surface is empty");
  OGRSpatialReferenceH dst = OSRNewSpatialReference(nullptr);
  OGRSpatialReferenceH geo = OSRNewSpatialReference(nullptr);
  std::unique_ptr<void, void (*)(void*)> hold_dst(dst,
                                                  [](void* p) { OSRDestroySpatialReference(p); });
  std::unique_ptr<void, void (*)(void*)> hold_geo(geo,
                                                  [](void* p) { OSRDestroySpatialReference(p); });
  if (OSRSetFromUserInput(dst, crs.c_str()) != OGRERR_NONE || !OSRIsProjected(dst))
    return MakeError(ErrorCode::kInvalidArgument, "'" + crs + "' is not a projected CRS");
  OSRImportFromEPSG(geo, 4326);
  OSRSetAxisMappingStrategy(geo, OAMS_TRADITIONAL_GIS_ORDER);  // lon, lat
  OSRSetAxisMappingStrategy(dst, OAMS_TRADITIONAL_GIS_ORDER);
  OGRCoordinateTransformationH to_proj = OCTNewCoordinateTransformation(geo, dst);
  OGRCoordinateTransformationH to_geo = OCTNewCoordinateTransformation(dst, geo);
  std::unique_ptr<void, void (*)(void*)> hold_a(
      to_proj, [](void* p) { OCTDestroyCoordinateTransformation(p); });
  std::unique_ptr<void, void (*)(void*)> hold_b(
      to_geo, [](void* p) { OCTDestroyCoordinateTransformation(p); });
  if (!to_proj || !to_geo) return GdalError("no transformation to " + crs);

  // The heightmap's extent in the projected CRS, on a grid aligned to multiples of a cell.
  const double cell = h.cell_m;
  double x0 = INFINITY, y0 = INFINITY, x1 = -INFINITY, y1 = -INFINITY;
  for (double ex : {h.x(0) - cell, h.x(h.nx - 1) + cell}) {
    for (double ny : {h.y(0) - cell, h.y(h.ny - 1) + cell}) {
      const Geodetic g = frame.ToGeodetic({ex, ny, 0});
      double x = g.lon_deg, y = g.lat_deg, z = 0;
      if (!OCTTransform(to_proj, 1, &x, &y, &z)) return GdalError("transform to " + crs);
      x0 = std::min(x0, x), y0 = std::min(y0, y), x1 = std::max(x1, x), y1 = std::max(y1, y);
    }
  }
  x0 = std::floor(x0 / cell) * cell, y0 = std::floor(y0 / cell) * cell;
  x1 = std::ceil(x1 / cell) * cell, y1 = std::ceil(y1 / cell) * cell;
  DemExport out;
  out.cell_m = cell;
  out.width = static_cast<int>(std::lround((x1 - x0) / cell));
  out.height = static_cast<int>(std::lround((y1 - y0) / cell));
  const size_t n = static_cast<size_t>(out.width) * out.height;
  constexpr float kNoData = -9999.0f;
  std::vector<float> elev(n, kNoData), sigma(n, kNoData), count(n, 0.0f);
  std::vector<double> xs(out.width), ys(out.width), zs(out.width);
  for (int r = 0; r < out.height; ++r) {
    for (int c = 0; c < out.width; ++c) {
      xs[c] = x0 + (c + 0.5) * cell;
      ys[c] = y1 - (r + 0.5) * cell;
      zs[c] = 0;
    }
    if (!OCTTransform(to_geo, out.width, xs.data(), ys.data(), zs.data()))
      return GdalError("transform from " + crs);
    for (int c = 0; c < out.width; ++c) {
      const Eigen::Vector3d p = frame.ToEnu({ys[c], xs[c], frame.origin().height_m});
      float z = 0, w = 0;
      if (!SampleSurface(h, p.x(), p.y(), z, w)) continue;
      const size_t k = static_cast<size_t>(r) * out.width + c;
      elev[k] = z;
      count[k] = w;
      sigma[k] = static_cast<float>(config.sounding_sigma_m / std::sqrt(std::max(1.0f, w)));
      ++out.observed;
    }
  }

  Dataset mem(
      GDALCreate(GDALGetDriverByName("MEM"), "", out.width, out.height, 3, GDT_Float32, nullptr));
  if (!mem) return GdalError("MEM dataset");
  double gt[6] = {x0, cell, 0, y1, 0, -cell};
  GDALSetGeoTransform(mem.get(), gt);
  char* wkt = nullptr;
  OSRExportToWkt(dst, &wkt);
  GDALSetProjection(mem.get(), wkt);
  CPLFree(wkt);
  const char* names[3] = {"elevation_m", "sigma_m", "count"};
  std::vector<float>* data[3] = {&elev, &sigma, &count};
  for (int b = 0; b < 3; ++b) {
    GDALRasterBandH band = GDALGetRasterBand(mem.get(), b + 1);
    GDALSetDescription(band, names[b]);
    GDALSetRasterNoDataValue(band, kNoData);
    if (GDALRasterIO(band, GF_Write, 0, 0, out.width, out.height, data[b]->data(), out.width,
                     out.height, GDT_Float32, 0, 0) != CE_None)
      return GdalError("write band");
  }
  GDALSetMetadataItem(mem.get(), "VERTICAL_DATUM", vertical_datum.c_str(), nullptr);
  GDALSetMetadataItem(mem.get(), "ELEVATION_UNITS", "metre", nullptr);
  GDALSetMetadataItem(
      mem.get(), "SITE_ORIGIN",
      (std::to_string(frame.origin().lat_deg) + " " + std::to_string(frame.origin().lon_deg) + " " +
       std::to_string(frame.origin().height_m))
          .c_str(),
      nullptr);
  char** opts = nullptr;
  opts = CSLSetNameValue(opts, "COMPRESS", "DEFLATE");
  opts = CSLSetNameValue(opts, "PREDICTOR", "YES");
  opts = CSLSetNameValue(opts, "OVERVIEWS", "AUTO");
  opts = CSLSetNameValue(opts, "BLOCKSIZE", "512");
  Dataset cog(GDALCreateCopy(GDALGetDriverByName("COG"), path.c_str(), mem.get(), FALSE, opts,
                             nullptr, nullptr));
  CSLDestroy(opts);
  if (!cog) return GdalError("write " + path);
  return out;
}

}  // namespace strata::mapping
