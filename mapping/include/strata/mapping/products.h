/// @file products.h
/// @brief The product rows a version writes (DESIGN.md sections 7 and 9): only the tiles
/// whose footprint its changed leaves touch (plus a margin) are regenerated, at every zoom
/// from the native one down to the zoom where the site fits one tile.
#pragma once

#include <string>
#include <vector>

#include "strata/mapping/dem_pyramid.h"
#include "strata/mapping/mesh_tile.h"
#include "strata/mapping/site_frame.h"
#include "strata/mapping/store.h"
#include "strata/mapping/tsdf_volume.h"
#include "strata/result.h"

namespace strata::mapping {

struct ProductOptions {
  DemOptions dem;
  /// Cells beyond a changed leaf whose surface may change with it: DropIsolatedCells'
  /// window (2), FillSmallHoles' passes (2) and the bilinear sample (1).
  int margin_cells = 6;
  /// Mesh tiles (layer "mesh", GLB) at this many zooms from the native one down (the
  /// near field of a 3D view; lower zooms are DEM only). 0 = none.
  int mesh_levels = 2;
  MeshOptions mesh;
  /// False with a reason naming the field ("dem: ...", "mesh: ...") if out of range.
  bool IsValid(std::string* why) const;
};

/// The site's DEM zooms: native (cells no larger than a voxel) and the overview zoom of
/// the footprint `native_range` covers.
struct DemZooms {
  int native = 0, min = 0;
};
DemZooms DemZoomsOf(const SiteFrame& frame, double voxel_m, const TileRange* native_range,
                    int tile_px = 256);

/// The rows of the next version: for layers "dem" and "mesh", every tile whose content
/// differs from the store's latest (a changed tile, or a removal where nothing is
/// observed any more). Mesh tiles are meshed from the volume at each of their zooms.
/// `volume` is the map after the version's integrations, `changes` what they changed;
/// the store is read for the current rows. A store without DEM rows (new, or migrated
/// from schema 1) gets the whole pyramid. Errors: the store's.
Result<std::vector<TileRow>> UpdateProducts(const TsdfVolume& volume, const ChangeSet& changes,
                                            const SiteFrame& frame, const Store& store,
                                            const ProductOptions& config = {});

/// The tile's cells from a "dem" row (PackDemTile). Errors: kCorrupt.
Result<DemTile> DemTileOf(const TileRow& row);

}  // namespace strata::mapping
