/// @file diff_products.h
/// @brief The products of two versions (DESIGN.md section 7): their cut/fill volumes over
/// the cells observed in both (volumes.h), the native DEM tiles that differ, and one DEM
/// tile's height change as bytes (raw float32, or a colour PNG with its ramp).
///
/// The server and the CLI both ask these for their diffs, so that a diff is computed one
/// way only: the server adds its caching and HTTP answers, the CLI its text.
#pragma once

#include <cstdint>
#include <string>
#include <vector>

#include "strata/core/tiles.h"
#include "strata/mapping/dem_tile.h"
#include "strata/mapping/store.h"
#include "strata/mapping/volumes.h"
#include "strata/result.h"

namespace strata::mapping {

/// The cut/fill report of two versions (volumes.h) and the tiles that differ.
struct DiffReport {
  int64_t from = 0, to = 0;
  VolumeReport volumes;
  std::vector<TileId> changed_native;  ///< native-zoom DEM tiles that differ
};

/// Cut/fill from version `from` to `to`: each is reconstructed from `store` (with the
/// site's TSDF settings), `from` first, and their product surfaces (ProductSurface) are
/// compared by ComputeVolumes with `options`. Errors: the store's (kNotFound, kCorrupt).
Result<VolumeReport> DiffVolumes(const Store& store, int64_t from, int64_t to,
                                 const VolumeOptions& options = {});

/// The DiffReport of two versions: DiffVolumes with the default options, and the DEM
/// tiles at `native_zoom` that the versions after the lower id, up to the higher one,
/// wrote (changed or removed), sorted. Errors: the store's.
Result<DiffReport> DiffVersions(const Store& store, int64_t from, int64_t to, int native_zoom);

enum class DiffFormat { kPng, kF32 };

/// The bytes of the diff tile `id` from its DEM cells at two versions (nullptr: no row at
/// that version). The tile has the cells' size (256 without either); the change is
/// to - from, NaN where a cell is not observed in both, everywhere when a row is missing
/// or the sizes differ. kF32: raw float32 as EncodeDemF32; kPng: RGBA (DiffColour, up to
/// 2 m). Errors: EncodePng's.
Result<std::string> EncodeDiffTile(const TileId& id, const DemTile* from, const DemTile* to,
                                   DiffFormat format);

/// The diff PNG legend: RGBA; transparent where not observed in both versions or where
/// |change| < 0.05 m; lowered (cut) from light to dark red, raised (fill) from light to
/// dark blue, linearly in |change| up to `scale_m` (2 m), saturated beyond.
void DiffColour(float change_m, double scale_m, uint8_t rgba[4]);

}  // namespace strata::mapping
