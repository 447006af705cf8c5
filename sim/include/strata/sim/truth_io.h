/// @file truth_io.h
/// @brief Ground-truth files: TUM trajectories and terrain GeoTIFFs.
#pragma once

#include <Eigen/Geometry>
#include <cstdio>
#include <string>

#include "strata/mapping/site_frame.h"
#include "strata/result.h"
#include "strata/sim/terrain.h"

namespace strata::sim {

/// EPSG code of the UTM zone containing (lat, lon): 326zz north, 327zz south.
int UtmEpsg(double lat_deg, double lon_deg);

/// Writes `t x y z qx qy qz qw` lines (DESIGN.md section 2: T_map_body, map ENU, body FRD).
class TumWriter {
 public:
  /// @throw std::runtime_error if the file cannot be created.
  explicit TumWriter(const std::string& path);
  ~TumWriter();
  TumWriter(const TumWriter&) = delete;
  TumWriter& operator=(const TumWriter&) = delete;
  void Write(double t_s, const Eigen::Vector3d& p_map, const Eigen::Quaterniond& q_map_body);
  /// Flushes and closes. Errors: kIo.
  Result<void> Close();

 private:
  std::FILE* f_;
  std::string path_;
};

/// The terrain as a float32 GeoTIFF in the UTM zone of the site (cell `cell_m`),
/// resampled from the local ENU grid through geodetic coordinates; elevation = metres
/// above the site datum. Cells outside the local grid are nodata (-9999).
Result<void> WriteTerrainUtm(const TerrainGrid& grid, const mapping::SiteFrame& site,
                             const std::string& path, double cell_m);
/// The local ENU grid itself (no CRS; geotransform in site metres), for `--base`.
Result<void> WriteTerrainLocal(const TerrainGrid& grid, const std::string& path);
Result<TerrainGrid> ReadTerrainLocal(const std::string& path);
/// Both of the above into `dir`: terrain<suffix>.tif (UTM) and terrain_local<suffix>.tif.
/// @return the local file's name.
Result<std::string> WriteTerrainFiles(const TerrainGrid& grid, const mapping::SiteFrame& site,
                                      const std::string& dir, const std::string& suffix,
                                      double cell_m);

}  // namespace strata::sim
