/// @file tsdf_batch.h
/// @brief Internal to tsdf_integrate.cpp and tsdf_batch.cpp: the state the stages of
/// TsdfVolume::IntegrateRays share (a batch's rays), and its stages done once per batch, not
/// per ray: the order by tile, and finding and adding the leaves the bands need.
#pragma once

#include <tbb/enumerable_thread_specific.h>

#include <Eigen/Core>
#include <cstdint>
#include <limits>
#include <memory>
#include <utility>
#include <vector>

#include "strata/mapping/tsdf_volume.h"
#include "tsdf_traverse.h"

namespace strata::mapping::detail {

/// Leaf keys, a list per thread (duplicates possible).
using KeyLists = tbb::enumerable_thread_specific<std::vector<uint64_t>>;

/// A ray of the batch, with its scan (for the origin), direction, range and the tile of
/// its hit; 56 bytes, as the march reads them in tile order. Tiles are columns of
/// tile_leaves x tile_leaves leaves, wider than any ray's band (and beam footprint)
/// reaches, so a ray writes only into its own tile and the 8 around it.
struct Ray {
  Eigen::Vector3d u;
  double range;
  float w, half_width;  // half_width > 0: beam model
  int tx, ty;
  uint32_t scan;
};
static_assert(sizeof(Ray) == 56);

/// The tx of a point's slot that gives no ray (not finite, or closer than a voxel).
inline constexpr int kNoTile = std::numeric_limits<int>::min();

/// What the stages share: the batch's scans and settings, and its rays, made in parallel
/// one slot per point (in scan order) by MakeRays in tsdf_integrate.cpp, with the keys of
/// the leaves their truncation bands need.
struct Batch {
  Batch(const std::vector<ScanView>& scans_in, const TsdfOptions& config, int tile_leaves,
        std::vector<size_t>&& first_ray_in)
      : scans(scans_in),
        vs(config.voxel_m),
        trunc(config.truncation_m),
        band(config.carve_band_m),
        inv_vs(1.0 / vs),
        inv_tile(1.0 / (Leaf::DIM * tile_leaves)),
        first_ray(std::move(first_ray_in)),
        n_rays(first_ray.back()),
        rays(new Ray[n_rays]) {}

  const std::vector<ScanView>& scans;
  const double vs, trunc, band;
  const double inv_vs, inv_tile;        // a coordinate's tile: TileOf in tsdf_integrate.cpp
  const std::vector<size_t> first_ray;  // scan i's slots: [first_ray[i], first_ray[i + 1])
  const size_t n_rays;
  // Not zeroed first (a batch's rays are some MB, and MakeRays writes every slot).
  const std::unique_ptr<Ray[]> rays;
  size_t valid_rays = 0;  // slots with a ray (tx != kNoTile)
  KeyLists needed;        // the leaves of the rays' truncation bands
};

/// Tiles of one colour (tx mod 3, ty mod 3) are 3 tiles apart, so their rays never write
/// the same leaf: each colour's tiles run in parallel, the colours one after another.
struct Tile {
  size_t begin, end;  // in TileOrder::order
  int color;
};

/// Rays by tile (batch order within a tile): the order of updates is fixed by the data,
/// so the result does not depend on the number of threads.
struct TileOrder {
  std::vector<uint32_t> order;  // ray indices, by tile
  std::vector<Tile> tiles;
};

/// Order by tile: the batch's rays into `out` (empty before) by a counting sort (stable,
/// so batch order within a tile); the tiles are numbered in the order they first appear,
/// then counted and the rays placed. Serial: it runs on one thread beside the finding of
/// leaves (below), which reads nothing it writes.
void OrderByTile(const Batch& b, TileOrder& out);

/// Find leaves: which of the leaves `needed` are missing from `sdf` is asked in parallel
/// (lookups only: the tree does not change until all are answered); most exist already. A
/// duplicate key is only looked up again; the sdf and weight trees always have the same
/// leaves. @return the missing keys, in no order, duplicates possible.
std::vector<uint64_t> FindMissingLeaves(const KeyLists& needed, const openvdb::FloatGrid& sdf);

/// Find leaves, then: the missing leaves are built in parallel (allocating and filling them
/// was most of the serial time), each with the value and state of the tile it replaces, as
/// touchLeaf would; only putting them in the trees is serial (the only change of the
/// trees' topology in an integration). addLeaf replaces a leaf of the same origin, so the
/// keys are made unique first, and none of them has a leaf in either tree (the weight tree
/// has the sdf tree's leaves).
void AddLeaves(std::vector<uint64_t> missing, openvdb::FloatGrid& sdf, WeightGrid& weight);

}  // namespace strata::mapping::detail
