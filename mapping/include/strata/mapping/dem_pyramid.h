/// @file dem_pyramid.h
/// @brief The DEM tile pyramid of a site (DESIGN.md section 7): native-zoom tiles sampled
/// from the TSDF's top surface, lower zooms built from the zoom above (2 x 2 children
/// into one parent), down to the zoom where the site fits one tile.
#pragma once

#include <Eigen/Core>
#include <map>
#include <string>
#include <vector>

#include "strata/core/tiles.h"
#include "strata/mapping/dem_tile.h"
#include "strata/mapping/heightmap.h"
#include "strata/mapping/site_frame.h"
#include "strata/mapping/tsdf_volume.h"
#include "strata/result.h"

namespace strata::mapping {

struct DemOptions {
  int tile_px = 256;
  /// TSDF voxels below this weight are not surface. One ping's hit is weight 1, and a
  /// survey at 2 m/s leaves many columns hit once: isolated returns are dropped by their
  /// neighbours instead (DropIsolatedCells).
  float min_weight = 1.0f;
  /// A priori vertical sigma of one sounding, m: the uncertainty band is this over the
  /// square root of the observation count (the TSDF keeps no per-voxel variance).
  double sounding_sigma_m = 0.05;
  /// False with a reason naming the field for a value out of range.
  bool IsValid(std::string* why) const;
};

/// Where a site's tiles are: its bounds in EPSG:3857 and its zoom range.
struct SiteTiling {
  MercatorRect bounds;
  int native_zoom = 0;  ///< cells no larger than the voxel on the ground
  int min_zoom = 0;     ///< the site fits one tile
  int tile_px = 256;
  TileRange RangeAt(int z) const { return RangeOf(bounds, z); }
};

/// The tiling of a site whose map-frame (ENU) extent is [x0, x1] x [y0, y1] metres.
SiteTiling MakeSiteTiling(const SiteFrame& frame, double x0_m, double y0_m, double x1_m,
                          double y1_m, double voxel_m, int tile_px = 256);

/// The tiling of a version's map: MakeSiteTiling over the map-frame extent of the cell
/// edges around the volume's active voxels (a walk of the whole tree), with its voxel
/// size. `volume` must have an active voxel.
SiteTiling TilingOfVolume(const TsdfVolume& volume, const SiteFrame& frame, int tile_px = 256);

/// The surface products use: the TSDF's top surface (min_weight), isolated cells dropped,
/// one-cell gaps filled (heightmap.h). With `region`, only its columns (index space);
/// cells more than 5 from the region's edge are as they are in the whole surface.
Heightmap ProductSurface(const TsdfVolume& volume, const DemOptions& config = {},
                         const openvdb::CoordBBox* region = nullptr);

/// The surface at a map-frame point: bilinear between the observed cells of the four
/// around it (renormalized when some are unobserved). False if none is observed.
bool SampleSurface(const Heightmap& h, double x_m, double y_m, float& z_m, float& weight);

struct DemExport {
  int width = 0, height = 0;
  double cell_m = 0;
  int64_t observed = 0;  ///< cells with an elevation
};

/// The site DEM as a Cloud Optimized GeoTIFF in the projected CRS `crs` (e.g.
/// "EPSG:32629"), cells of the heightmap's size aligned to multiples of it: band 1
/// elevation above the site datum (m), band 2 vertical uncertainty (m), band 3 count;
/// float32, nodata -9999, deflate, overviews; the vertical datum in the metadata.
/// Errors: kInvalidArgument (CRS), kIo / kInternal (GDAL).
Result<DemExport> ExportDemCog(const Heightmap& h, const SiteFrame& frame, const std::string& crs,
                               const std::string& vertical_datum, const std::string& path,
                               const DemOptions& config = {});

/// Samples a native-zoom tile from a heightmap: each pixel centre is taken to the map
/// frame and interpolated bilinearly between the four surrounding cells that are
/// observed (nearest observed one if fewer; unobserved if none within one cell).
DemTile RenderTile(const Heightmap& h, const SiteFrame& frame, const TileId& id,
                   const DemOptions& config = {});

/// Re-renders, as RenderTile would, the pixels of `tile` whose bilinear sample touches a
/// map-frame cell (voxel column) inside `cells`; the other pixels are left as they are.
/// `h` must be exact one cell around `cells` (an incremental update's surface: the
/// changed columns plus the margin their change reaches). Returns the pixels re-made.
PixelRect RenderTilePart(const Heightmap& h, const SiteFrame& frame,
                         const openvdb::CoordBBox& cells, const DemOptions& config, DemTile& tile);

/// A parent tile from its four children (nullptr = absent): each parent cell is the mean
/// of the observed cells of its 2 x 2 children cells; counts add; sigma is that of the
/// mean.
DemTile Downsample(const TileId& parent, const DemTile* const children[4], int tile_px);

/// Re-makes, as Downsample would, the parent cells over `child_rect` of `child`, which is
/// the parent's child number `quadrant` (bit 0: east half, bit 1: south half). Each parent
/// cell depends on one child only, so an update patches a parent from the children it
/// changed. Returns the parent's pixels re-made. @throw std::invalid_argument if the
/// sizes differ or are odd.
PixelRect DownsampleInto(const DemTile& child, int quadrant, const PixelRect& child_rect,
                         DemTile& parent);

/// Every tile of the site's pyramid that has at least one observed cell.
std::map<TileId, DemTile> BuildDemPyramid(const TsdfVolume& volume, const SiteFrame& frame,
                                          const SiteTiling& tiling, const DemOptions& config = {});

}  // namespace strata::mapping
