/// @file sounding_projection.h
/// @brief Map-frame soundings as x y z in a projected CRS (GDAL/OGR), for other gridding
/// tools (`strata export soundings`).
#pragma once

#include <Eigen/Core>
#include <memory>
#include <span>
#include <string>
#include <vector>

#include "strata/mapping/site_frame.h"
#include "strata/result.h"

namespace strata::mapping {

/// A batch of projected points: x, y in the CRS, z in metres above the site datum.
struct ProjectedPoints {
  std::vector<double> x, y, z;
};

/// From the site's map frame into a projected CRS, as `ExportDemCog` places its cells:
/// the horizontal position at the datum (map z = 0) through WGS84 into the CRS; the height
/// stays map-frame z, the COG's elevation. Not thread-safe (one OGR transformation).
class SoundingProjection {
 public:
  /// `crs` as GDAL takes it ("EPSG:32629", WKT, PROJ). Errors: kInvalidArgument (not a
  /// projected CRS), kUnsupported (no transformation from WGS84 to it).
  static Result<SoundingProjection> Create(const SiteFrame& frame, const std::string& crs);
  ~SoundingProjection();
  SoundingProjection(SoundingProjection&&) noexcept;
  SoundingProjection& operator=(SoundingProjection&&) noexcept;

  /// `points_map` (map ENU) into `out`, resized to their number; its vectors are reused
  /// from batch to batch. Errors: kInternal (the transformation failed).
  Result<void> Project(std::span<const Eigen::Vector3f> points_map, ProjectedPoints& out);

 private:
  struct Impl;
  explicit SoundingProjection(std::unique_ptr<Impl> impl);
  std::unique_ptr<Impl> impl_;
};

}  // namespace strata::mapping
