// Mesh tiles from the TSDF: the cut-out, the clipping and welding, and ExtractMeshTile's steps.
// A little over 400 lines: the steps' loops call the clipping and welding, kept in this TU.
#include "strata/mapping/mesh_tile.h"

#include <meshoptimizer.h>
#include <openvdb/tools/VolumeToMesh.h>

#include <Eigen/Geometry>

#include <algorithm>
#include <array>
#include <cmath>
#include <cstring>
#include <unordered_map>

#include "leaves_in.h"

namespace strata::mapping {
namespace {

Eigen::Vector2d MapToMercator(const SiteFrame& frame, double x, double y) {
  const Geodetic g = frame.ToGeodetic({x, y, 0.0});
  Eigen::Vector2d m;
  LonLatToMercator(g.lon_deg, g.lat_deg, m.x(), m.y());
  return m;
}

Eigen::Vector2d MercatorToMap(const SiteFrame& frame, double x, double y) {
  double lon = 0, lat = 0;
  MercatorToLonLat(x, y, lon, lat);
  return frame.ToEnu({lat, lon, frame.origin().height_m}).head<2>();
}

/// The part of the TSDF a tile needs, at a sampling stride, and its surface mask.
struct Cutout {
  openvdb::FloatGrid::Ptr sdf;
  openvdb::BoolGrid::Ptr cells;  ///< cells (by their min corner) whose edges may carry surface
};

/// The surface mask of a cut-out from its valid voxels (on the grid of `xform`).
///
/// OpenVDB's mask is by edge: the quad of an edge of cell ijk (its edges from ijk in +x,
/// +y, +z) joins the vertices of the four cells around that edge, which together span
/// ijk + [-1, 1]^3 except ijk - (1, 1, 1). The edges of ijk are meshed only if all those
/// voxels are valid, so that every vertex comes from a well-observed cell: crossings
/// between the back (solid, -trunc) or edges of the band and the unobserved background
/// (+trunc) are not surface.
openvdb::BoolGrid::Ptr SurfaceCells(const openvdb::BoolGrid& valid,
                                    const openvdb::math::Transform& xform) {
  openvdb::BoolGrid::Ptr cells = openvdb::BoolGrid::create(false);
  cells->setTransform(xform.copy());
  auto cell_acc = cells->getAccessor();
  const auto& valid_tree = valid.tree();
  // Leaf by leaf, the valid flags of the leaf and the voxel around it in a dense 10^3 block
  // (27 leaf lookups instead of 26 per voxel).
  std::array<uint8_t, 1000> near{};
  const auto at = [](int x, int y, int z) { return (x + 1) * 100 + (y + 1) * 10 + (z + 1); };
  for (auto leaf = valid_tree.cbeginLeaf(); leaf; ++leaf) {
    const openvdb::Coord o = leaf->origin();
    near.fill(0);
    for (int d = 0; d < 27; ++d) {
      const int dx = d % 3 - 1, dy = (d / 3) % 3 - 1, dz = d / 9 - 1;
      const auto* nb =
          d == 13 ? &*leaf : valid_tree.probeConstLeaf(o.offsetBy(8 * dx, 8 * dy, 8 * dz));
      if (!nb) continue;
      // The voxels of the neighbour within one of this leaf: all 8 along an axis where
      // it is this leaf's, else the one next to it.
      const int x0 = dx < 0 ? 7 : 0, x1 = dx > 0 ? 0 : 7;
      const int y0 = dy < 0 ? 7 : 0, y1 = dy > 0 ? 0 : 7;
      const int z0 = dz < 0 ? 7 : 0, z1 = dz > 0 ? 0 : 7;
      for (int x = x0; x <= x1; ++x)
        for (int y = y0; y <= y1; ++y)
          for (int z = z0; z <= z1; ++z)
            if (nb->isValueOn((x << 6) | (y << 3) | z))
              near[at(x + 8 * dx, y + 8 * dy, z + 8 * dz)] = 1;
    }
    for (auto v = leaf->cbeginValueOn(); v; ++v) {
      const openvdb::Index n = v.pos();
      const int x = n >> 6, y = (n >> 3) & 7, z = n & 7;
      bool all = true;
      for (int d = 1; d < 27 && all; ++d)  // d = 0 is (-1, -1, -1)
        all = near[at(x + d % 3 - 1, y + (d / 3) % 3 - 1, z + d / 9 - 1)];
      if (all) cell_acc.setValueOn(v.getCoord());
    }
  }
  return cells;
}

/// Copies the active voxels of the index columns [lo, hi] (x and y; fine index space, all
/// z) that lie on the stride lattice into a grid of voxel `stride * voxel`, and builds the
/// surface mask from the well-observed ones (MeshOptions::min_weight).
Cutout Cut(const TsdfVolume& volume, int stride, const openvdb::Coord& lo, const openvdb::Coord& hi,
           float min_weight) {
  const double cell_m = volume.config().voxel_m * stride;
  const float trunc = static_cast<float>(volume.config().truncation_m);
  Cutout c;
  c.sdf = openvdb::FloatGrid::create(trunc);
  c.sdf->setTransform(openvdb::math::Transform::createLinearTransform(cell_m));
  c.sdf->setGridClass(openvdb::GRID_LEVEL_SET);  // negative inside: outward normals up
  auto valid = openvdb::BoolGrid::create(false);
  auto sdf_acc = c.sdf->getAccessor();
  auto valid_acc = valid->getAccessor();
  auto w_acc = volume.weight()->getConstAccessor();
  const uint32_t min_code = volume.WeightCodeAtLeast(min_weight);
  const int lattice = stride - 1;  // stride is a power of two
  constexpr int kFar = 1 << 29;
  const openvdb::CoordBBox columns(openvdb::Coord(lo.x(), lo.y(), -kFar),
                                   openvdb::Coord(hi.x(), hi.y(), kFar));
  const auto& w_tree = volume.weight()->tree();
  ForEachLeafIn(volume.sdf()->tree(), columns, [&](const auto& leaf) {
    const auto* w_leaf = w_tree.probeConstLeaf(leaf.origin());  // the SDF's topology
    const openvdb::CoordBBox b = leaf.getNodeBoundingBox();
    if (stride == 1 && w_leaf && b.min().x() >= lo.x() && b.max().x() <= hi.x() &&
        b.min().y() >= lo.y() && b.max().y() <= hi.y()) {
      // A leaf inside the columns at full resolution: copied whole, the inactive voxels
      // set to the background as a voxel-by-voxel copy leaves them.
      auto* copy = new openvdb::FloatTree::LeafNodeType(leaf);
      for (auto off = copy->beginValueOff(); off; ++off) off.setValue(trunc);
      sdf_acc.addLeaf(copy);
      auto* valid_leaf = valid_acc.touchLeaf(leaf.origin());
      for (auto v = leaf.cbeginValueOn(); v; ++v)
        if (w_leaf->getValue(v.pos()) >= min_code && std::abs(*v) < trunc)
          valid_leaf->setValueOn(v.pos());
      return;
    }
    for (auto v = leaf.cbeginValueOn(); v; ++v) {
      const openvdb::Coord ijk = v.getCoord();
      if (ijk.x() < lo.x() || ijk.x() > hi.x() || ijk.y() < lo.y() || ijk.y() > hi.y()) continue;
      if ((ijk.x() | ijk.y() | ijk.z()) & lattice) continue;
      const openvdb::Coord q(ijk.x() / stride, ijk.y() / stride, ijk.z() / stride);
      sdf_acc.setValue(q, *v);
      const uint32_t w = w_leaf ? w_leaf->getValue(v.pos()) : w_acc.getValue(ijk);
      if (w >= min_code && std::abs(*v) < trunc) valid_acc.setValueOn(q);
    }
  });
  c.cells = SurfaceCells(*valid, c.sdf->transform());
  return c;
}

/// A vertex while clipping: EPSG:3857 position, map position and normal.
struct ClipVertex {
  Eigen::Vector2d m;
  Eigen::Vector3d p, n;
};

bool Before(const ClipVertex& a, const ClipVertex& b) {
  if (a.m.x() != b.m.x()) return a.m.x() < b.m.x();
  if (a.m.y() != b.m.y()) return a.m.y() < b.m.y();
  return a.p.z() < b.p.z();
}

/// Where segment ab crosses the line m[axis] = value. The endpoints are put in a canonical
/// order first, so that the two tiles sharing the line compute the same point bit for bit.
ClipVertex Crossing(const ClipVertex& a0, const ClipVertex& b0, int axis, double value) {
  const bool swap = Before(b0, a0);
  const ClipVertex& a = swap ? b0 : a0;
  const ClipVertex& b = swap ? a0 : b0;
  const double t = (value - a.m[axis]) / (b.m[axis] - a.m[axis]);
  ClipVertex r{a.m + t * (b.m - a.m), a.p + t * (b.p - a.p), a.n + t * (b.n - a.n)};
  r.m[axis] = value;
  return r;
}

/// Sutherland-Hodgman against the half plane sign * (m[axis] - value) >= 0 (points on the
/// line are inside both tiles that share it).
void ClipHalfPlane(const std::vector<ClipVertex>& in, int axis, double value, double sign,
                   std::vector<ClipVertex>& out) {
  out.clear();
  const auto inside = [&](const ClipVertex& v) { return sign * (v.m[axis] - value) >= 0; };
  for (size_t i = 0; i < in.size(); ++i) {
    const ClipVertex& cur = in[i];
    const ClipVertex& next = in[(i + 1) % in.size()];
    const bool ci = inside(cur), ni = inside(next);
    if (ci) out.push_back(cur);
    if (ci != ni) out.push_back(Crossing(cur, next, axis, value));
  }
}

/// Welds vertices by exact map position (equal computations give equal bits).
class VertexWelder {
 public:
  uint32_t Add(const Eigen::Vector3d& p, const Eigen::Vector3d& n) {
    Key k;
    std::memcpy(k.bits.data(), p.data(), sizeof(k.bits));
    auto [it, inserted] = index_.try_emplace(k, static_cast<uint32_t>(points.size()));
    if (inserted) {
      points.push_back(p);
      normals.push_back(n);
    }
    return it->second;
  }
  std::vector<Eigen::Vector3d> points, normals;

 private:
  struct Key {
    std::array<uint64_t, 3> bits;
    bool operator==(const Key&) const = default;
  };
  struct Hash {
    size_t operator()(const Key& k) const {
      return k.bits[0] * 0x9E3779B97F4A7C15ull ^ (k.bits[1] + 0x632BE59BD9B4E019ull) * 31 ^
             k.bits[2];
    }
  };
  std::unordered_map<Key, uint32_t, Hash> index_;
};

/// Simplifies in place (meshoptimizer, Garland & Heckbert quadrics) to an absolute error,
/// with the topological border (the tile's edges and holes) locked, and drops the
/// vertices no triangle uses.
void Simplify(MeshTile& t, double error_m) {
  if (t.indices.empty() || !(error_m > 0)) return;
  const float* pos = t.positions.front().data();
  const size_t n = t.positions.size();
  const float scale = meshopt_simplifyScale(pos, n, sizeof(Eigen::Vector3f));
  std::vector<uint32_t> out(t.indices.size());
  const size_t count = meshopt_simplify(
      out.data(), t.indices.data(), t.indices.size(), pos, n, sizeof(Eigen::Vector3f), 0,
      static_cast<float>(error_m / scale), meshopt_SimplifyLockBorder, nullptr);
  out.resize(count);
  std::vector<uint32_t> remap(n, ~0u);
  std::vector<Eigen::Vector3f> positions, normals;
  for (uint32_t& i : out) {
    if (remap[i] == ~0u) {
      remap[i] = static_cast<uint32_t>(positions.size());
      positions.push_back(t.positions[i]);
      if (!t.normals.empty()) normals.push_back(t.normals[i]);
    }
    i = remap[i];
  }
  t.positions = std::move(positions);
  t.normals = std::move(normals);
  t.indices = std::move(out);
}

/// Triangle list of a mesh tile's surface: vertex indices into the mesher's points.
using Triangles = std::vector<std::array<uint32_t, 3>>;

/// A tile's header: its id, the site origin, the sampling voxel and the tile's origin (its
/// centre at map height 0, in the map frame and as geodetic). No geometry yet.
MeshTile StartTile(const SiteFrame& frame, const TileId& id, const MercatorRect& b, double cell_m) {
  MeshTile tile;
  tile.id = id;
  tile.site_origin = frame.origin();
  tile.voxel_m = cell_m;
  tile.origin_map << MercatorToMap(frame, (b.x0 + b.x1) / 2, (b.y0 + b.y1) / 2), 0.0;
  const Geodetic og = frame.ToGeodetic(tile.origin_map);
  tile.origin_lon_deg = og.lon_deg;
  tile.origin_lat_deg = og.lat_deg;
  tile.origin_h_m = og.height_m;
  return tile;
}

/// 1. The tile's footprint in the map frame (a near-square, slightly rotated by the
/// meridian convergence), plus the margin, as sampling-lattice index columns [lo, hi].
void FootprintColumns(const SiteFrame& frame, const MercatorRect& b, int stride, double cell_m,
                      const MeshOptions& config, openvdb::Coord& lo, openvdb::Coord& hi) {
  double x0 = INFINITY, y0 = INFINITY, x1 = -INFINITY, y1 = -INFINITY;
  for (double u : {0.0, 0.5, 1.0}) {
    for (double v : {0.0, 0.5, 1.0}) {
      const Eigen::Vector2d p =
          MercatorToMap(frame, b.x0 + u * (b.x1 - b.x0), b.y0 + v * (b.y1 - b.y0));
      x0 = std::min(x0, p.x()), x1 = std::max(x1, p.x());
      y0 = std::min(y0, p.y()), y1 = std::max(y1, p.y());
    }
  }
  const double pad = (config.margin_voxels + 1) * cell_m;
  const auto lattice = [&](double m, bool up) {
    return stride * static_cast<int>(up ? std::ceil(m / cell_m) : std::floor(m / cell_m));
  };
  lo = openvdb::Coord(lattice(x0 - pad, false), lattice(y0 - pad, false), 0);
  hi = openvdb::Coord(lattice(x1 + pad, true), lattice(y1 + pad, true), 0);
}

/// 2. The triangles of the mesher's polygons, pool by pool (its quads first, then its
/// triangles), wound counter-clockwise seen from outside.
Triangles Triangulate(const openvdb::tools::VolumeToMesh& mesher) {
  const openvdb::Vec3s* pts = mesher.pointList().get();
  Triangles tris;
  for (size_t i = 0; i < mesher.polygonPoolListSize(); ++i) {
    const openvdb::tools::PolygonPool& pool = mesher.polygonPoolList()[i];
    for (size_t q = 0; q < pool.numQuads(); ++q) {
      // OpenVDB quads are clockwise seen from outside (Houdini's convention): reversed,
      // and split along the shorter diagonal.
      const openvdb::Vec4I& v = pool.quad(q);
      const uint32_t a = v[3], bq = v[2], c = v[1], d = v[0];
      if ((pts[a] - pts[c]).lengthSqr() <= (pts[bq] - pts[d]).lengthSqr()) {
        tris.push_back({a, bq, c});
        tris.push_back({a, c, d});
      } else {
        tris.push_back({a, bq, d});
        tris.push_back({bq, c, d});
      }
    }
    for (size_t t = 0; t < pool.numTriangles(); ++t) {
      const openvdb::Vec3I& v = pool.triangle(t);
      tris.push_back({v[2], v[1], v[0]});
    }
  }
  return tris;
}

/// 3. Vertex normals of the unclipped surface (area weighted), and each vertex a triangle
/// uses in EPSG:3857 (the others are left default).
std::vector<ClipVertex> MapVertices(const SiteFrame& frame,
                                    const openvdb::tools::VolumeToMesh& mesher,
                                    const Triangles& tris) {
  const openvdb::Vec3s* pts = mesher.pointList().get();
  const size_t n_pts = mesher.pointListSize();
  const auto point = [&](uint32_t i) {
    return Eigen::Vector3d(pts[i].x(), pts[i].y(), pts[i].z());
  };
  std::vector<Eigen::Vector3d> normal(n_pts, Eigen::Vector3d::Zero());
  for (const auto& t : tris) {
    const Eigen::Vector3d a = point(t[0]);
    const Eigen::Vector3d area2 = (point(t[1]) - a).cross(point(t[2]) - a);
    for (uint32_t i : t) normal[i] += area2;
  }
  std::vector<ClipVertex> verts(n_pts);
  std::vector<char> mapped(n_pts, 0);
  for (const auto& t : tris) {
    for (uint32_t i : t) {
      if (mapped[i]) continue;
      mapped[i] = 1;
      const Eigen::Vector3d p = point(i);
      verts[i] = {MapToMercator(frame, p.x(), p.y()), p, normal[i].normalized()};
    }
  }
  return verts;
}

/// 4. Clips every triangle at the tile's edges (Sutherland & Hodgman 1974): x first, then
/// y, the same order in every tile, and fans the polygons left into `indices` (welded
/// vertices into `weld`; degenerate triangles dropped).
void ClipToTile(const MercatorRect& b, const std::vector<ClipVertex>& verts, const Triangles& tris,
                VertexWelder& weld, std::vector<uint32_t>& indices) {
  const std::array<std::array<double, 3>, 4> planes = {
      {{0, b.x0, 1}, {0, b.x1, -1}, {1, b.y0, 1}, {1, b.y1, -1}}};
  std::vector<ClipVertex> poly, next;
  for (const auto& t : tris) {
    poly = {verts[t[0]], verts[t[1]], verts[t[2]]};
    for (const auto& [axis, value, sign] : planes) {
      ClipHalfPlane(poly, static_cast<int>(axis), value, sign, next);
      std::swap(poly, next);
      if (poly.size() < 3) break;
    }
    if (poly.size() < 3) continue;
    std::vector<uint32_t> ids;
    for (const ClipVertex& v : poly) ids.push_back(weld.Add(v.p, v.n));
    for (size_t j = 1; j + 1 < ids.size(); ++j) {
      const uint32_t a = ids[0], bi = ids[j], c = ids[j + 1];
      if (a == bi || bi == c || a == c) continue;
      const Eigen::Vector3d& pa = weld.points[a];
      if ((weld.points[bi] - pa).cross(weld.points[c] - pa).squaredNorm() < 1e-20) continue;
      indices.insert(indices.end(), {a, bi, c});
    }
  }
}

/// 5. Tile-local positions (and normals) of the welded vertices the tile's triangles use,
/// in the order of first use; vertices no triangle kept are dropped by the compaction.
void CompactVertices(const VertexWelder& weld, bool normals, MeshTile& tile) {
  std::vector<uint32_t> remap(weld.points.size(), ~0u);
  for (uint32_t& i : tile.indices) {
    if (remap[i] == ~0u) {
      remap[i] = static_cast<uint32_t>(tile.positions.size());
      tile.positions.push_back((weld.points[i] - tile.origin_map).cast<float>());
      if (normals) tile.normals.push_back(weld.normals[i].normalized().cast<float>());
    }
    i = remap[i];
  }
}

}  // namespace

bool MeshOptions::IsValid(std::string* why) const {
  const auto fail = [&](const char* m) {
    if (why) *why = m;
    return false;
  };
  if (!(min_weight > 0)) return fail("min_weight must be positive");
  if (!(margin_voxels >= 2)) return fail("margin_voxels must be at least 2");
  if (!(base_error_m >= 0)) return fail("base_error_m must be >= 0");
  if (!(lod_error_voxels >= 0)) return fail("lod_error_voxels must be >= 0");
  if (full_res_levels < 0) return fail("full_res_levels must be >= 0");
  if (draco_position_bits != 0 && (draco_position_bits < 8 || draco_position_bits > 24))
    return fail("draco_position_bits must be 0 (automatic) or 8..24");
  if (draco_normal_bits < 4 || draco_normal_bits > 16) return fail("draco_normal_bits: 4..16");
  return true;
}

Result<MeshTile> ExtractMeshTile(const TsdfVolume& volume, const SiteFrame& frame, const TileId& id,
                                 int native_zoom, const MeshOptions& config) {
  std::string why;
  if (!config.IsValid(&why)) return MakeError(ErrorCode::kInvalidArgument, "mesh config: " + why);
  if (!IsValidTile(id))
    return MakeError(ErrorCode::kInvalidArgument, "invalid tile " + id.ToString());
  const int k = std::max(0, native_zoom - id.z);
  if (k > 30) return MakeError(ErrorCode::kInvalidArgument, "native zoom out of range");
  const int stride = 1 << std::max(0, k - config.full_res_levels);
  const double voxel_m = volume.config().voxel_m, cell_m = voxel_m * stride;
  if (stride > 1 && cell_m > volume.config().truncation_m / 2)
    return MakeError(ErrorCode::kUnsupported,
                     "mesh tile " + id.ToString() + ": too far below the native zoom");

  const MercatorRect b = TileBounds(id);
  MeshTile tile = StartTile(frame, id, b, cell_m);
  openvdb::Coord lo, hi;
  FootprintColumns(frame, b, stride, cell_m, config, lo, hi);

  // 2. Surface of the masked cells (OpenVDB volumeToMesh, adaptivity 0: one vertex per
  // cell, one quad per crossed edge).
  const Cutout cut = Cut(volume, stride, lo, hi, config.min_weight);
  if (cut.cells->empty()) return tile;
  openvdb::tools::VolumeToMesh mesher(/*isovalue=*/0.0, /*adaptivity=*/0.0);
  mesher.setSurfaceMask(cut.cells);
  mesher(*cut.sdf);
  const Triangles tris = Triangulate(mesher);
  if (tris.empty()) return tile;

  const std::vector<ClipVertex> verts = MapVertices(frame, mesher, tris);  // 3.
  VertexWelder weld;
  ClipToTile(b, verts, tris, weld, tile.indices);  // 4.
  CompactVertices(weld, config.normals, tile);     // 5.
  // 6. Level of detail.
  Simplify(tile,
           k == 0 ? config.base_error_m : voxel_m * std::ldexp(1.0, k) * config.lod_error_voxels);
  return tile;
}

}  // namespace strata::mapping
