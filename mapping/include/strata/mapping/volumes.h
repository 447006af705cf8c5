/// @file volumes.h
/// @brief Height change between two versions and cut/fill volumes (DESIGN.md section 7).
///
/// Computed on the TSDF's voxel columns in the site's local ENU frame (GeographicLib
/// LocalCartesian): a metric frame whose areas are true ground areas to within 1e-6 over
/// a site (closer than the UTM grid's 0.9996 scale), never in Web Mercator cells (their
/// area is inflated by 1/cos^2(latitude), 1.74x at 40.7 N). Only cells observed in both
/// versions count (with the product surface: observed, or one-cell gaps filled from at
/// least 4 observed neighbours). Heightmaps of different cell sizes have no common cell.
///
/// Change detection follows the DEM-of-difference practice of geomorphology (Wheaton et
/// al. 2010, "Accounting for uncertainty in DEMs from repeat topographic surveys"): a
/// cell's change counts towards cut or fill only beyond its level of detection,
/// `lod_sigmas` times the combined vertical sigma of the two surfaces; without it, the
/// sounding noise over a whole pit would add several percent of phantom cut and fill.
/// The net volume is reported over every common cell as well (noise cancels there).
#pragma once

#include <Eigen/Core>
#include <string>
#include <vector>

#include "strata/mapping/heightmap.h"
#include "strata/mapping/site_frame.h"
#include "strata/result.h"

namespace strata::mapping {

/// A polygon in the map frame (ENU metres), outer ring only, not closed (last != first).
struct Polygon {
  std::vector<Eigen::Vector2d> ring;
  bool Contains(const Eigen::Vector2d& p) const;
};

/// Reads a GeoJSON Polygon or MultiPolygon (a bare geometry, a Feature or a
/// FeatureCollection; WGS84 lon/lat per RFC 7946; holes are ignored) into map-frame
/// polygons. Errors name the file: kIo, kInvalidArgument.
Result<std::vector<Polygon>> ReadGeoJsonPolygons(const std::string& path, const SiteFrame& frame);

struct VolumeOptions {
  double sounding_sigma_m = 0.05;  ///< per-sounding vertical sigma; cell sigma = this / sqrt(w)
  double lod_sigmas = 1.96;        ///< level of detection (95 %)
  const std::vector<Polygon>* polygons = nullptr;  ///< restrict to their union
  /// False with a reason naming the field for a value out of range.
  bool IsValid(std::string* why) const;
};

struct VolumeReport {
  int64_t cells = 0;  ///< observed in both (inside the polygons)
  double cell_area_m2 = 0;
  double area_m2 = 0;  ///< cells * cell area
  double cut_m3 = 0;   ///< material removed (surface lowered beyond the LoD), >= 0
  double fill_m3 = 0;  ///< material added (raised beyond the LoD), >= 0
  double cut_area_m2 = 0, fill_area_m2 = 0;
  double net_m3 = 0;  ///< sum of (to - from) over all common cells (fill - cut, no LoD)
  /// 1-sigma of net_m3 from the cells' sigmas, taken as independent (a lower bound: the
  /// errors of neighbouring cells are correlated).
  double net_sigma_m3 = 0;
  double max_lowering_m = 0, max_raising_m = 0;
};

/// Height change from `from` to `to` (heightmaps of the same voxel size).
VolumeReport ComputeVolumes(const Heightmap& from, const Heightmap& to,
                            const VolumeOptions& options = {});

}  // namespace strata::mapping
