/// @file heightmap.h
/// @brief The TSDF's top surface as a height grid (topmost zero crossing per column).
#pragma once

#include <cmath>
#include <vector>

#include "strata/mapping/tsdf_volume.h"

namespace strata::mapping {

/// Heights on the voxel columns of a TSDF: cell (i, j) is the column of voxels
/// (i0 + i, j0 + j, *), centred at ((i0 + i) * voxel, (j0 + j) * voxel) in map ENU.
struct Heightmap {
  int i0 = 0, j0 = 0, nx = 0, ny = 0;
  double cell_m = 0;
  std::vector<float> z_m;     ///< elevation of the surface, NaN where none was observed
  std::vector<float> weight;  ///< smaller of the two voxel weights at the crossing
  float at(int i, int j) const { return z_m[static_cast<size_t>(j) * nx + i]; }
  double x(int i) const { return (i0 + i) * cell_m; }
  double y(int j) const { return (j0 + j) * cell_m; }
};

/// Per column, the topmost crossing from D > 0 (in front) to D <= 0 (behind) between two
/// vertically adjacent voxels that both have weight >= `min_weight`, linearly
/// interpolated. Low-weight voxels (outliers, eroded surfaces) are ignored.
/// With `region`, only the columns inside it (index space; its z range is ignored).
Heightmap ExtractTopSurface(const TsdfVolume& volume, float min_weight,
                            const openvdb::CoordBBox* region = nullptr);

/// Drops cells whose height is more than `max_dev_m` from the median of the observed
/// cells in the (2 r + 1)^2 window around them, and cells with fewer than 3 observed
/// cells around them in it: isolated returns (multipath, fish) that a low weight
/// threshold lets through. Returns the number dropped.
int64_t DropIsolatedCells(Heightmap& h, int r = 2, double max_dev_m = 0.3);

/// Fills gaps between observed cells, as gridding software interpolates within a search
/// radius: per pass, an unobserved cell with at least `min_neighbours` observed cells
/// among its 8 neighbours (taken from the previous pass) gets their mean height and
/// weight. Sparse along-track sampling (pings 2 voxels apart) leaves such one-cell gaps.
/// Edges do not grow far: a cell beyond an edge has at most 3 observed neighbours.
void FillSmallHoles(Heightmap& h, int passes = 2, int min_neighbours = 4);

}  // namespace strata::mapping
