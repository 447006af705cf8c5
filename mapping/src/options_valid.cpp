/// @file options_valid.cpp
/// @brief IsValid of strata::mapping's product options (ProductOptions, DemOptions,
/// VolumeOptions), in the style of TsdfOptions's: one rule a line, each written positively
/// inside !( ) so that a NaN fails it.
#include <cmath>
#include <string>

#include "strata/core/tiles.h"
#include "strata/mapping/dem_pyramid.h"
#include "strata/mapping/products.h"
#include "strata/mapping/volumes.h"

namespace strata::mapping {

bool DemOptions::IsValid(std::string* why) const {
  auto fail = [&](const char* m) {
    if (why) *why = m;
    return false;
  };
  // As `strata export tiles --tile-size`.
  if (!(tile_px == 256 || tile_px == 512)) return fail("tile_px must be 256 or 512");
  if (!(min_weight >= 0 && std::isfinite(min_weight)))
    return fail("min_weight must be finite and >= 0");
  if (!(sounding_sigma_m > 0 && std::isfinite(sounding_sigma_m)))
    return fail("sounding_sigma_m must be > 0");
  return true;
}

bool ProductOptions::IsValid(std::string* why) const {
  auto fail = [&](const std::string& m) {
    if (why) *why = m;
    return false;
  };
  if (std::string nested; !dem.IsValid(&nested)) return fail("dem: " + nested);
  // The reach of the surface filters (DropIsolatedCells 2, FillSmallHoles 2, the bilinear
  // sample 1): a smaller margin leaves stale cells beside a change.
  if (!(margin_cells >= 5 && margin_cells <= 4096))
    return fail("margin_cells must be in [5, 4096]");
  if (!(mesh_levels >= 0 && mesh_levels <= kMaxZoom))
    return fail("mesh_levels must be in [0, " + std::to_string(kMaxZoom) + "]");
  if (mesh_levels > 0) {
    if (std::string nested; !mesh.IsValid(&nested)) return fail("mesh: " + nested);
  }
  return true;
}

bool VolumeOptions::IsValid(std::string* why) const {
  auto fail = [&](const char* m) {
    if (why) *why = m;
    return false;
  };
  if (!(sounding_sigma_m > 0 && std::isfinite(sounding_sigma_m)))
    return fail("sounding_sigma_m must be > 0");
  // As `strata diff --lod`.
  if (!(lod_sigmas >= 0 && std::isfinite(lod_sigmas))) return fail("lod_sigmas must be >= 0");
  return true;
}

}  // namespace strata::mapping
