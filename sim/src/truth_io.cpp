#include "strata/sim/truth_io.h"

#include "strata/ingest/pose_trajectory.h"

#include <gdal_priv.h>
#include <ogr_spatialref.h>
#include <GeographicLib/UTMUPS.hpp>

#include <cmath>
#include <memory>
#include <stdexcept>
#include <vector>

namespace strata::sim {
namespace {

constexpr float kNoData = -9999.0f;

struct GdalClose {
  void operator()(GDALDataset* d) const { GDALClose(d); }
};
using Dataset = std::unique_ptr<GDALDataset, GdalClose>;

Result<Dataset> CreateTiff(const std::string& path, int nx, int ny) {
  GDALAllRegister();
  auto* driver = GetGDALDriverManager()->GetDriverByName("GTiff");
  char** options = nullptr;
  options = CSLSetNameValue(options, "COMPRESS", "DEFLATE");
  options = CSLSetNameValue(options, "PREDICTOR", "3");
  options = CSLSetNameValue(options, "TILED", "YES");
  Dataset ds(driver->Create(path.c_str(), nx, ny, 1, GDT_Float32, options));
  CSLDestroy(options);
  if (!ds) return MakeError(ErrorCode::kIo, "cannot create GeoTIFF '" + path + "'");
  return ds;
}

}  // namespace

int UtmEpsg(double lat_deg, double lon_deg) {
  const int zone = GeographicLib::UTMUPS::StandardZone(lat_deg, lon_deg);
  return (lat_deg >= 0 ? 32600 : 32700) + zone;
}

TumWriter::TumWriter(const std::string& path) : f_(std::fopen(path.c_str(), "w")), path_(path) {
  if (!f_) throw std::runtime_error("cannot create trajectory file '" + path + "'");
}
TumWriter::~TumWriter() {
  if (f_) std::fclose(f_);
}
void TumWriter::Write(double t, const Eigen::Vector3d& p, const Eigen::Quaterniond& q) {
  std::fputs(ingest::TumLine(t, p, q).c_str(), f_);
}
Result<void> TumWriter::Close() {
  const bool ok = std::fclose(f_) == 0;
  f_ = nullptr;
  if (!ok) return MakeError(ErrorCode::kIo, "cannot write trajectory file '" + path_ + "'");
  return {};
}

Result<void> WriteTerrainUtm(const TerrainGrid& grid, const mapping::SiteFrame& site,
                             const std::string& path, double cell_m) {
  const auto& o = site.origin();
  const int epsg = UtmEpsg(o.lat_deg, o.lon_deg);
  const int zone = epsg % 100;
  const bool north = epsg < 32700;
  // UTM bounding box of the local grid's corners.
  double e0 = INFINITY, e1 = -INFINITY, n0 = INFINITY, n1 = -INFINITY;
  const double xs[2] = {grid.x0(), grid.x0() + (grid.nx() - 1) * grid.cell()};
  const double ys[2] = {grid.y0(), grid.y0() + (grid.ny() - 1) * grid.cell()};
  for (double x : xs) {
    for (double y : ys) {
      const mapping::Geodetic g = site.ToGeodetic({x, y, 0});
      int z = 0;
      bool nh = false;
      double e = 0, n = 0;
      GeographicLib::UTMUPS::Forward(g.lat_deg, g.lon_deg, z, nh, e, n, zone);
      e0 = std::min(e0, e), e1 = std::max(e1, e), n0 = std::min(n0, n), n1 = std::max(n1, n);
    }
  }
  e0 = std::floor(e0 / cell_m) * cell_m;
  n1 = std::ceil(n1 / cell_m) * cell_m;
  const int nx = static_cast<int>(std::ceil((e1 - e0) / cell_m));
  const int ny = static_cast<int>(std::ceil((n1 - n0) / cell_m));
  std::vector<float> z(static_cast<size_t>(nx) * ny, kNoData);
  const double gx1 = xs[1], gy1 = ys[1];
  for (int r = 0; r < ny; ++r) {
    for (int c = 0; c < nx; ++c) {
      const double e = e0 + (c + 0.5) * cell_m, n = n1 - (r + 0.5) * cell_m;
      double lat = 0, lon = 0;
      GeographicLib::UTMUPS::Reverse(zone, north, e, n, lat, lon);
      const Eigen::Vector3d p = site.ToEnu({lat, lon, o.height_m});
      if (p.x() < grid.x0() || p.x() > gx1 || p.y() < grid.y0() || p.y() > gy1) continue;
      z[static_cast<size_t>(r) * nx + c] = static_cast<float>(grid.Height(p.x(), p.y()));
    }
  }
  auto ds = CreateTiff(path, nx, ny);
  if (!ds) return ds.error();
  OGRSpatialReference srs;
  srs.importFromEPSG(epsg);
  (*ds)->SetSpatialRef(&srs);
  double gt[6] = {e0, cell_m, 0, n1, 0, -cell_m};
  (*ds)->SetGeoTransform(gt);
  (*ds)->SetMetadataItem("VERTICAL_DATUM", "site datum (origin ellipsoidal height), metres");
  auto* band = (*ds)->GetRasterBand(1);
  band->SetNoDataValue(kNoData);
  if (band->RasterIO(GF_Write, 0, 0, nx, ny, z.data(), nx, ny, GDT_Float32, 0, 0, nullptr) !=
      CE_None) {
    return MakeError(ErrorCode::kIo, "cannot write GeoTIFF '" + path + "'");
  }
  return {};
}

Result<void> WriteTerrainLocal(const TerrainGrid& grid, const std::string& path) {
  auto ds = CreateTiff(path, grid.nx(), grid.ny());
  if (!ds) return ds.error();
  // Row 0 is the north edge; cell centres at x0 + i * cell, so the edge is half a cell out.
  const double top = grid.y0() + (grid.ny() - 0.5) * grid.cell();
  double gt[6] = {grid.x0() - 0.5 * grid.cell(), grid.cell(), 0, top, 0, -grid.cell()};
  (*ds)->SetGeoTransform(gt);
  (*ds)->SetMetadataItem("STRATA_FRAME", "site map ENU, metres from the origin");
  std::vector<float> rows(grid.values().size());
  for (int j = 0; j < grid.ny(); ++j) {
    for (int i = 0; i < grid.nx(); ++i) {
      rows[static_cast<size_t>(grid.ny() - 1 - j) * grid.nx() + i] = grid.at(i, j);
    }
  }
  if ((*ds)->GetRasterBand(1)->RasterIO(GF_Write, 0, 0, grid.nx(), grid.ny(), rows.data(),
                                        grid.nx(), grid.ny(), GDT_Float32, 0, 0,
                                        nullptr) != CE_None) {
    return MakeError(ErrorCode::kIo, "cannot write GeoTIFF '" + path + "'");
  }
  return {};
}

Result<TerrainGrid> ReadTerrainLocal(const std::string& path) {
  GDALAllRegister();
  Dataset ds(GDALDataset::Open(path.c_str(), GDAL_OF_RASTER | GDAL_OF_READONLY));
  if (!ds) return MakeError(ErrorCode::kIo, "cannot open terrain '" + path + "'");
  double gt[6];
  if (ds->GetGeoTransform(gt) != CE_None || gt[1] <= 0 || gt[1] != -gt[5]) {
    return MakeError(ErrorCode::kInvalidArgument,
                     "terrain '" + path + "' has no square-cell geotransform");
  }
  const int nx = ds->GetRasterXSize(), ny = ds->GetRasterYSize();
  const double cell = gt[1];
  TerrainGrid grid(gt[0] + 0.5 * cell, gt[3] - (ny - 0.5) * cell, cell, nx, ny, 0.0f);
  std::vector<float> rows(static_cast<size_t>(nx) * ny);
  if (ds->GetRasterBand(1)->RasterIO(GF_Read, 0, 0, nx, ny, rows.data(), nx, ny, GDT_Float32, 0, 0,
                                     nullptr) != CE_None) {
    return MakeError(ErrorCode::kIo, "cannot read terrain '" + path + "'");
  }
  for (int j = 0; j < ny; ++j) {
    for (int i = 0; i < nx; ++i) grid.at(i, j) = rows[static_cast<size_t>(ny - 1 - j) * nx + i];
  }
  return grid;
}

Result<std::string> WriteTerrainFiles(const TerrainGrid& grid, const mapping::SiteFrame& site,
                                      const std::string& dir, const std::string& suffix,
                                      double cell_m) {
  if (auto w = WriteTerrainUtm(grid, site, dir + "/terrain" + suffix + ".tif", cell_m); !w) {
    return w.error();
  }
  const std::string local = "terrain_local" + suffix + ".tif";
  if (auto w = WriteTerrainLocal(grid, dir + "/" + local); !w) return w.error();
  return local;
}

}  // namespace strata::sim
