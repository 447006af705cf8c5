/// @file dem_evaluation.h
/// @brief DEM rasters against a true terrain on the same cells (GDAL), as `strata eval dem`
/// reports them.
#pragma once

#include <cstdint>
#include <functional>
#include <string>
#include <vector>

#include "strata/mapping/site_frame.h"
#include "strata/result.h"

namespace strata::mapping {

/// The true terrain in map ENU: cell centres (x0 + i * cell, y0 + j * cell) for i < nx,
/// j < ny, and its height anywhere between them. A plain description, so that mapping
/// needs no simulator type (the CLI wraps sim::TerrainGrid::Height, a bilinear height).
struct DemTruth {
  double x0_m = 0, y0_m = 0, cell_m = 1;
  int nx = 0, ny = 0;
  std::function<double(double x_m, double y_m)> height;
};

/// The errors (DEM - truth) of one DEM over the compared cells.
struct DemErrorStats {
  std::string path;
  uint64_t valid_cells = 0;  ///< cells with a value in this DEM (compared or not)
  double rms_m = 0, mean_m = 0;
  double median_abs_m = 0, p95_abs_m = 0, max_abs_m = 0;  ///< of |error|
  uint64_t over_half_m = 0;                               ///< cells with |error| > 0.5 m
};

/// The comparison of all DEMs on their common grid.
struct DemEvaluation {
  std::string crs;  ///< "AUTHORITY:CODE" of the DEMs' CRS, "(WKT)" without one
  double cell_m = 0;
  int width = 0, height = 0;
  uint64_t compared_cells = 0;      ///< cells every DEM has and the truth covers
  uint64_t outside_truth = 0;       ///< cells every DEM has outside the truth
  std::vector<DemErrorStats> dems;  ///< in the order of the paths
};

/// Band 1 of each DEM (GeoTIFF or any GDAL raster, nodata honoured), all on one north-up
/// grid; a DEM without a CRS is taken to be in the others'. Over the cells every DEM has,
/// each cell centre goes through WGS84 into `frame` (at the origin's height, as the COG's
/// cells were sampled); where the truth covers it, its height there is the reference.
/// Errors (messages name the file): kIo (open, read), kInvalidArgument (no north-up
/// geotransform, no CRS at all, another grid or CRS, no common cell), kUnsupported (no
/// transformation to WGS84), kInternal (the transformation failed).
Result<DemEvaluation> EvaluateDems(const std::vector<std::string>& dem_paths, const DemTruth& truth,
                                   const SiteFrame& frame);

}  // namespace strata::mapping
