/// @file mesh_tile.h
/// @brief Mesh tiles (DESIGN.md section 7): the TSDF's zero surface inside one
/// WebMercatorQuad tile, clipped at the tile's edges so that neighbours meet, simplified per
/// level of detail, and delivered as Draco-compressed GLB (KHR_draco_mesh_compression).
///
/// Pipeline per tile: cut the TSDF around the tile (plus a margin) -> surface mask of
/// well-observed cells -> OpenVDB volumeToMesh (adaptivity 0) -> quads to triangles ->
/// clip at the tile's edges (lines of constant EPSG:3857 x and y) -> meshoptimizer
/// simplification with the border locked -> tile-local ENU.
///
/// The horizontal link between the map frame and EPSG:3857 is the one the DEM tiles use:
/// a map point (x, y) lies at the longitude/latitude of SiteFrame::ToGeodetic({x, y, 0});
/// heights stay map-frame z (metres above the site origin's datum).
#pragma once

#include <Eigen/Core>
#include <cstdint>
#include <string>
#include <vector>

#include "strata/core/tiles.h"
#include "strata/mapping/site_frame.h"
#include "strata/mapping/tsdf_volume.h"
#include "strata/result.h"

namespace strata::mapping {

/// Mesh tile settings. Levels: a tile of zoom z is k = native_zoom - z levels below native.
struct MeshOptions {
  /// Surface mask: surface is made from well-observed voxels only (active, weight >=
  /// min_weight, |sdf| < truncation): every vertex's cell and the four cells around every
  /// meshed edge consist of them. Without it the back of the truncation band and its edges
  /// become extra surfaces.
  float min_weight = 2.0f;
  /// The TSDF is meshed this many (sampling) voxels beyond the tile on every side, so the
  /// triangles that cross an edge are the same from both tiles. At least 2.
  double margin_voxels = 3;
  /// Simplification error at the native zoom, m (0 = not simplified).
  double base_error_m = 0.0;
  /// At k >= 1 levels below native the target error is voxel * 2^k * lod_error_voxels
  /// metres. It is meshoptimizer's error (an area-weighted RMS distance of the collapsed
  /// vertices to the original faces' planes); the worst face deviates up to about twice
  /// that. 0.25 keeps that under about one pixel of a 256 px rendering of the tile.
  double lod_error_voxels = 0.25;
  /// Levels below native meshed from every voxel; further down the TSDF is point-sampled
  /// every 2^(k - full_res_levels) voxels, which needs that spacing to be at most half the
  /// truncation (else ExtractMeshTile fails with kUnsupported: serve DEM tiles there).
  int full_res_levels = 2;
  /// Vertex normals (unit, from the unclipped surface, so neighbours agree) in NORMAL.
  bool normals = true;
  /// Draco position quantization, bits; 0 = automatic: the fewest bits (8..24) whose step
  /// over the tile's extent is at most voxel / 32.
  int draco_position_bits = 0;
  int draco_normal_bits = 10;  ///< Draco normal quantization, bits (4..16)
  /// @return false with a reason if a field is out of range.
  bool IsValid(std::string* why) const;
};

/// One mesh tile. Positions are in the site's map frame (ENU axes at the site origin,
/// metres) minus origin_map: x east, y north, z up. Triangles are counter-clockwise seen
/// from the side the surface faces (the water side, where the TSDF is positive).
struct MeshTile {
  TileId id;
  std::vector<Eigen::Vector3f> positions;  ///< tile-local ENU, m
  std::vector<Eigen::Vector3f> normals;    ///< unit, per vertex; empty if not requested
  std::vector<uint32_t> indices;           ///< 3 per triangle
  /// The tile's origin: its centre at map height 0, in the map frame, and as geodetic.
  Eigen::Vector3d origin_map = Eigen::Vector3d::Zero();
  double origin_lon_deg = 0, origin_lat_deg = 0, origin_h_m = 0;
  Geodetic site_origin;  ///< the site frame's origin (the axes of the positions)
  double voxel_m = 0;    ///< the sampling voxel the mesh was made at, m
  size_t triangles() const { return indices.size() / 3; }
  bool empty() const { return indices.empty(); }
};

/// The TSDF's zero surface inside tile `id`, clipped exactly at the tile's bounds,
/// simplified for k = native_zoom - id.z levels below native (tile-border vertices locked,
/// meshopt_SimplifyLockBorder). A vertex created on an edge is computed from the same
/// segment, in the same order, by both tiles that share the edge, so they meet exactly.
/// An empty tile is an empty MeshTile, not an error. Thread-safe for concurrent calls
/// while no integration runs.
/// Errors: kInvalidArgument (invalid tile or config), kUnsupported (k too large for the
/// volume's truncation, see MeshOptions::full_res_levels).
Result<MeshTile> ExtractMeshTile(const TsdfVolume& volume, const SiteFrame& frame, const TileId& id,
                                 int native_zoom, const MeshOptions& config = {});

/// GLB 2.0 bytes of a mesh tile: one node, one mesh, one triangle primitive with POSITION
/// (and NORMAL), Draco-compressed (KHR_draco_mesh_compression, used and required). The
/// node's matrix maps tile-local ENU into glTF's Y-up frame, (x, y, z)_gltf = (east, up,
/// -north); the node's and the asset's extras hold {"origin_enu_m", "origin_lon_deg",
/// "origin_lat_deg", "origin_h_m", "tile": [z, x, y], "site_origin": {...}, "frame",
/// "voxel_m"}.
/// Accessor counts and POSITION min/max are those of the decoded Draco mesh.
/// Errors: kInvalidArgument (invalid tile or not mesh.id, empty mesh: serve 204, bad
/// indices, positions or normals, invalid config), kInternal (Draco).
Result<std::string> EncodeMeshGlb(const MeshTile& mesh, const TileId& id,
                                  const MeshOptions& config = {});

}  // namespace strata::mapping
