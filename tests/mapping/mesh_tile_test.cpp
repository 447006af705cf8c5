// Mesh tiles against analytic surfaces (a tilted plane, a dome): vertices on the surface
// and inside the tile, neighbours meeting exactly, LOD with the border kept, the surface
// mask, and the GLB read back with nlohmann-json and the Draco decoder.
#include "strata/mapping/mesh_tile.h"

#include <draco/compression/decode.h>
#include <gtest/gtest.h>

#include <Eigen/Geometry>
#include <Eigen/LU>

#include <algorithm>
#include <cmath>
#include <cstring>
#include <functional>
#include <map>
#include <nlohmann/json.hpp>

namespace strata::mapping {
namespace {

constexpr double kVoxel = 0.10, kTrunc = 0.50;

using Field = std::function<double(const Eigen::Vector3d&)>;

/// A TSDF filled directly: every voxel of [lo, hi] (map frame) within the truncation band
/// of the signed distance `sdf` (m, positive above the surface) is active with that value
/// and weight `weight`.
TsdfVolume MakeVolume(const Field& sdf, const Field& weight, const Eigen::Vector3d& lo,
                      const Eigen::Vector3d& hi) {
  TsdfVolume v;  // voxel 0.10 m, truncation 0.50 m (the defaults)
  const openvdb::Coord a = v.VoxelOf(lo), b = v.VoxelOf(hi);
  for (int ox = a.x() & ~7; ox <= b.x(); ox += 8) {
    for (int oy = a.y() & ~7; oy <= b.y(); oy += 8) {
      for (int oz = a.z() & ~7; oz <= b.z(); oz += 8) {
        uint64_t active[8] = {0};
        float d[512], w[512];
        bool any = false;
        for (int i = 0; i < 512; ++i) {
          const openvdb::Coord c(ox + (i >> 6), oy + ((i >> 3) & 7), oz + (i & 7));
          const Eigen::Vector3d p = v.CenterOf(c);
          const double di = sdf(p);
          d[i] = static_cast<float>(kTrunc);
          w[i] = 0;
          if (c.x() < a.x() || c.x() > b.x() || c.y() < a.y() || c.y() > b.y()) continue;
          if (std::abs(di) > kTrunc) continue;
          d[i] = static_cast<float>(di);
          w[i] = static_cast<float>(weight(p));
          active[i >> 6] |= uint64_t{1} << (i & 63);
          any = true;
        }
        if (any) v.SetLeaf({ox, oy, oz}, active, d, w);
      }
    }
  }
  return v;
}

// The plane z = -10 + 0.1 x and its unit normal.
const Eigen::Vector3d kPlaneNormal = Eigen::Vector3d(-0.1, 0, 1).normalized();
double PlaneSdf(const Eigen::Vector3d& p) {
  return (p.z() - (-10 + 0.1 * p.x())) / std::sqrt(1.01);
}
// A dome: the sphere of radius 30 m about (0, 0, -40), top at z = -10.
double DomeSdf(const Eigen::Vector3d& p) { return (p - Eigen::Vector3d(0, 0, -40)).norm() - 30; }

Eigen::Vector2d ToMercator(const SiteFrame& f, const Eigen::Vector3d& p) {
  const Geodetic g = f.ToGeodetic({p.x(), p.y(), 0.0});
  Eigen::Vector2d m;
  LonLatToMercator(g.lon_deg, g.lat_deg, m.x(), m.y());
  return m;
}

/// Orders points along a tile edge: by map y for an edge of constant x, and vice versa.
auto Along(int axis) {
  return [axis](const Eigen::Vector3d& a, const Eigen::Vector3d& b) { return a[axis] < b[axis]; };
}

Eigen::Vector3d MapOf(const MeshTile& t, size_t i) {
  return t.origin_map + t.positions[i].cast<double>();
}

struct MeshTileTest : ::testing::Test {
  const SiteFrame frame{Geodetic{42.2, -8.7, 0.0}};
  const int native = NativeZoom(42.2, kVoxel);
  /// The tile of zoom native - 1 holding the site origin, and its four children.
  TileId parent, child[4];
  void SetUp() override {
    double mx = 0, my = 0;
    LonLatToMercator(-8.7, 42.2, mx, my);
    parent = TileAt(mx, my, native - 1);
    for (int k = 0; k < 4; ++k)
      child[k] = {native, 2 * parent.x + (k & 1), 2 * parent.y + (k >> 1)};
  }
  /// A box (map frame) around the parent tile with 2 m to spare, z over [z0, z1].
  std::pair<Eigen::Vector3d, Eigen::Vector3d> Box(double z0, double z1) const {
    const MercatorRect b = TileBounds(parent);
    Eigen::Vector3d lo(INFINITY, INFINITY, z0), hi(-INFINITY, -INFINITY, z1);
    for (double x : {b.x0, b.x1}) {
      for (double y : {b.y0, b.y1}) {
        double lon = 0, lat = 0;
        MercatorToLonLat(x, y, lon, lat);
        const Eigen::Vector3d p = frame.ToEnu({lat, lon, 0.0});
        lo.head<2>() = lo.head<2>().cwiseMin(p.head<2>());
        hi.head<2>() = hi.head<2>().cwiseMax(p.head<2>());
      }
    }
    lo.head<2>() -= Eigen::Vector2d(2, 2);
    hi.head<2>() += Eigen::Vector2d(2, 2);
    return {lo, hi};
  }
  MeshTile Extract(const TsdfVolume& v, const TileId& id, const MeshOptions& c = {}) const {
    auto r = ExtractMeshTile(v, frame, id, native, c);
    EXPECT_TRUE(r.ok()) << (r.ok() ? "" : r.error().message);
    return r.ok() ? std::move(r).value() : MeshTile{};
  }
  /// Map positions of the vertices on the line m[axis] = value, sorted.
  std::vector<Eigen::Vector3d> OnLine(const MeshTile& t, int axis, double value) const {
    std::vector<Eigen::Vector3d> out;
    for (size_t i = 0; i < t.positions.size(); ++i) {
      if (std::abs(ToMercator(frame, MapOf(t, i))[axis] - value) < 1e-6) out.push_back(MapOf(t, i));
    }
    std::sort(out.begin(), out.end(), Along(1 - axis));
    return out;
  }
};

const Field kWell = [](const Eigen::Vector3d&) { return 5.0; };

TEST_F(MeshTileTest, PlaneTilesLieOnTheSurfaceCoverTheTileAndFaceUp) {
  const auto [lo, hi] = Box(-13, -7);
  const TsdfVolume v = MakeVolume(PlaneSdf, kWell, lo, hi);
  for (const TileId& id : child) {
    const MeshTile t = Extract(v, id);
    ASSERT_FALSE(t.empty()) << id.ToString();
    ASSERT_EQ(t.normals.size(), t.positions.size());
    const MercatorRect b = TileBounds(id);
    for (size_t i = 0; i < t.positions.size(); ++i) {
      const Eigen::Vector3d p = MapOf(t, i);
      ASSERT_LT(std::abs(PlaneSdf(p)), kVoxel / 10) << i;
      const Eigen::Vector2d m = ToMercator(frame, p);
      ASSERT_GE(m.x(), b.x0 - 1e-6);
      ASSERT_LE(m.x(), b.x1 + 1e-6);
      ASSERT_GE(m.y(), b.y0 - 1e-6);
      ASSERT_LE(m.y(), b.y1 + 1e-6);
      ASSERT_GT(t.normals[i].cast<double>().dot(kPlaneNormal), 0.999);
    }
    // Counter-clockwise from above, and no holes or overlaps: the triangles' areas
    // projected on the horizontal add up to the tile's footprint.
    double area = 0;
    for (size_t f = 0; f < t.indices.size(); f += 3) {
      const Eigen::Vector3d a = MapOf(t, t.indices[f]), e1 = MapOf(t, t.indices[f + 1]) - a,
                            e2 = MapOf(t, t.indices[f + 2]) - a;
      const Eigen::Vector3d n = e1.cross(e2);
      ASSERT_GT(n.dot(kPlaneNormal), 0) << "triangle " << f / 3 << " faces down";
      area += n.z() / 2;
    }
    // Footprint: the four corners in the map frame (a near-square, edges straight to 1e-6).
    Eigen::Vector2d c[4];
    const double cx[4] = {b.x0, b.x1, b.x1, b.x0}, cy[4] = {b.y0, b.y0, b.y1, b.y1};
    for (int k = 0; k < 4; ++k) {
      double lon = 0, lat = 0;
      MercatorToLonLat(cx[k], cy[k], lon, lat);
      c[k] = frame.ToEnu({lat, lon, 0.0}).head<2>();
    }
    double footprint = 0;
    for (int k = 0; k < 4; ++k) {
      const Eigen::Vector2d &p = c[k], &q = c[(k + 1) % 4];
      footprint += (p.x() * q.y() - q.x() * p.y()) / 2;
    }
    EXPECT_NEAR(area, footprint, 1e-4 * footprint) << id.ToString();
  }
}

TEST_F(MeshTileTest, NeighboursShareTheVerticesOfTheirCommonEdge) {
  const auto [lo, hi] = Box(-13, -7);
  const TsdfVolume v = MakeVolume(PlaneSdf, kWell, lo, hi);
  const MeshTile west = Extract(v, child[0]), east = Extract(v, child[1]),
                 south = Extract(v, child[2]);
  // West | east share x = west.x1; north (child 0) / south share y = child 0's y0.
  const auto check = [&](const MeshTile& a, const MeshTile& b, int axis, double value) {
    const auto ea = OnLine(a, axis, value), eb = OnLine(b, axis, value);
    ASSERT_GT(ea.size(), 100u);  // an edge of about 14 m, 0.1 m voxels
    ASSERT_EQ(ea.size(), eb.size());
    for (size_t i = 0; i < ea.size(); ++i) EXPECT_LT((ea[i] - eb[i]).norm(), 1e-3) << i;
  };
  check(west, east, 0, TileBounds(child[0]).x1);
  check(west, south, 1, TileBounds(child[0]).y0);
}

TEST_F(MeshTileTest, ParentTileIsSimplifiedWithItsBorderKept) {
  // A dome, so that simplification has something to keep.
  const auto [lo, hi] = Box(-17, -9);
  const TsdfVolume v = MakeVolume(DomeSdf, kWell, lo, hi);
  const MeshTile p = Extract(v, parent);
  size_t children_triangles = 0;
  std::vector<Eigen::Vector3d> west_edge;  // the parent's west edge, from its children
  const MercatorRect pb = TileBounds(parent);
  for (int k = 0; k < 4; ++k) {
    const MeshTile c = Extract(v, child[k]);
    children_triangles += c.triangles();
    for (size_t i = 0; i < c.positions.size(); ++i)
      ASSERT_LT(std::abs(DomeSdf(MapOf(c, i))), kVoxel / 10);
    if (k % 2 == 0) {
      const auto e = OnLine(c, 0, pb.x0);
      west_edge.insert(west_edge.end(), e.begin(), e.end());
    }
  }
  ASSERT_FALSE(p.empty());
  EXPECT_LT(p.triangles(), children_triangles / 2) << p.triangles() << " vs " << children_triangles;
  // Simplification keeps original vertices (on the surface), and its faces near the
  // target error, voxel * 2^1 * 0.25 = 0.05 m: meshoptimizer's error is an RMS distance
  // to the original faces' planes, the worst face deviates up to about twice that.
  for (size_t i = 0; i < p.positions.size(); ++i)
    ASSERT_LT(std::abs(DomeSdf(MapOf(p, i))), kVoxel / 10);
  double worst = 0;
  for (size_t f = 0; f < p.indices.size(); f += 3) {
    const Eigen::Vector3d c =
        (MapOf(p, p.indices[f]) + MapOf(p, p.indices[f + 1]) + MapOf(p, p.indices[f + 2])) / 3;
    worst = std::max(worst, std::abs(DomeSdf(c)));
  }
  std::printf("parent: %zu triangles (children %zu), worst face centroid %.3f m\n", p.triangles(),
              children_triangles, worst);
  EXPECT_LT(worst, 2 * 0.05);
  EXPECT_GT(worst, 0.25 * 0.05);  // it did simplify
  // The west edge: the same vertices as the children's (locked border), but for the one
  // the children's clipping made where their common edge meets it.
  const double mid_y = TileBounds(child[0]).y0;
  std::erase_if(west_edge, [&](const Eigen::Vector3d& q) {
    return std::abs(ToMercator(frame, q).y() - mid_y) < 1e-6;
  });
  std::sort(west_edge.begin(), west_edge.end(), Along(1));
  const auto pe = OnLine(p, 0, pb.x0);
  ASSERT_GT(pe.size(), 200u);
  ASSERT_EQ(pe.size(), west_edge.size());
  for (size_t i = 0; i < pe.size(); ++i) EXPECT_LT((pe[i] - west_edge[i]).norm(), 1e-3) << i;
}

TEST_F(MeshTileTest, LowWeightVoxelsCarryNoSurface) {
  // Weight 0.5 (< min_weight 2) over a 4 m x 4 m square inside child 0.
  const MercatorRect b = TileBounds(child[0]);
  double lon = 0, lat = 0;
  MercatorToLonLat((b.x0 + b.x1) / 2, (b.y0 + b.y1) / 2, lon, lat);
  const Eigen::Vector3d c = frame.ToEnu({lat, lon, 0.0});
  const auto in_square = [c](const Eigen::Vector3d& p, double half) {
    return std::abs(p.x() - c.x()) < half && std::abs(p.y() - c.y()) < half;
  };
  const Field weight = [&](const Eigen::Vector3d& p) { return in_square(p, 2.0) ? 0.5 : 5.0; };
  const auto [lo, hi] = Box(-13, -7);
  const TsdfVolume v = MakeVolume(PlaneSdf, weight, lo, hi);
  const auto count_inside = [&](const MeshTile& t) {
    int n = 0;
    for (size_t i = 0; i < t.positions.size(); ++i) n += in_square(MapOf(t, i), 2.0 - kVoxel);
    return n;
  };
  const MeshTile masked = Extract(v, child[0]);
  EXPECT_GT(masked.triangles(), 10000u);
  EXPECT_EQ(count_inside(masked), 0);
  // The hole's rim is made of well-observed cells only: on the plane.
  for (size_t i = 0; i < masked.positions.size(); ++i)
    ASSERT_LT(std::abs(PlaneSdf(MapOf(masked, i))), kVoxel / 10);
  MeshOptions permissive;
  permissive.min_weight = 0.4f;
  EXPECT_GT(count_inside(Extract(v, child[0], permissive)), 1000);  // the test can fail
}

TEST_F(MeshTileTest, CoarseLevelsSampleTheTsdfAndBadRequestsFail) {
  const auto [lo, hi] = Box(-13, -7);
  const TsdfVolume v = MakeVolume(PlaneSdf, kWell, lo, hi);
  // k = 3 levels below native: sampled every 2 voxels (0.2 m <= truncation / 2).
  double mx = 0, my = 0;
  LonLatToMercator(-8.7, 42.2, mx, my);
  const MeshTile t = Extract(v, TileAt(mx, my, native - 3));
  ASSERT_FALSE(t.empty());
  EXPECT_DOUBLE_EQ(t.voxel_m, 0.2);
  for (size_t i = 0; i < t.positions.size(); ++i)
    ASSERT_LT(std::abs(PlaneSdf(MapOf(t, i))), kVoxel / 10);
  auto r = ExtractMeshTile(v, frame, TileAt(mx, my, native - 4), native);
  ASSERT_FALSE(r.ok());
  EXPECT_EQ(r.error().code, ErrorCode::kUnsupported);
  // Far from the data: empty, not an error.
  auto far = ExtractMeshTile(v, frame, {native, child[0].x + 10, child[0].y}, native);
  ASSERT_TRUE(far.ok());
  EXPECT_TRUE(far->empty());
  EXPECT_FALSE(ExtractMeshTile(v, frame, {3, 9, 0}, native).ok());  // invalid tile
  MeshOptions bad;
  bad.margin_voxels = 1;
  auto r_bad = ExtractMeshTile(v, frame, child[0], native, bad);
  ASSERT_FALSE(r_bad.ok());
  EXPECT_EQ(r_bad.error().code, ErrorCode::kInvalidArgument);
}

uint32_t U32(const std::string& s, size_t at) {
  uint32_t v = 0;
  for (int k = 3; k >= 0; --k) v = (v << 8) | static_cast<uint8_t>(s[at + k]);
  return v;
}

TEST_F(MeshTileTest, GlbHoldsTheDracoMeshAndTheFrame) {
  const auto [lo, hi] = Box(-13, -7);
  const TsdfVolume v = MakeVolume(PlaneSdf, kWell, lo, hi);
  const MeshTile t = Extract(v, child[0]);
  ASSERT_FALSE(t.empty());
  auto glb = EncodeMeshGlb(t, child[0]);
  ASSERT_TRUE(glb.ok()) << glb.error().message;
  const std::string& g = *glb;
  std::printf("mesh tile %s: %zu vertices, %zu triangles, GLB %zu bytes\n",
              child[0].ToString().c_str(), t.positions.size(), t.triangles(), g.size());

  // GLB header and chunks (glTF 2.0 section 4.4).
  ASSERT_GE(g.size(), 28u);
  EXPECT_EQ(g.substr(0, 4), "glTF");
  EXPECT_EQ(U32(g, 4), 2u);
  EXPECT_EQ(U32(g, 8), g.size());
  const uint32_t json_len = U32(g, 12);
  EXPECT_EQ(U32(g, 16), 0x4E4F534Au);  // "JSON"
  EXPECT_EQ(json_len % 4, 0u);
  const size_t bin_at = 20 + json_len;
  ASSERT_LE(bin_at + 8, g.size());
  const uint32_t bin_len = U32(g, bin_at);
  EXPECT_EQ(U32(g, bin_at + 4), 0x004E4942u);  // "BIN\0"
  EXPECT_EQ(bin_at + 8 + bin_len, g.size());
  const auto j = nlohmann::json::parse(g.substr(20, json_len));

  const std::string draco_ext = "KHR_draco_mesh_compression";
  EXPECT_EQ(j["asset"]["version"], "2.0");
  EXPECT_EQ(j["extensionsRequired"], nlohmann::json::array({draco_ext}));
  EXPECT_EQ(j["extensionsUsed"], nlohmann::json::array({draco_ext}));
  ASSERT_EQ(j["meshes"].size(), 1u);
  ASSERT_EQ(j["meshes"][0]["primitives"].size(), 1u);
  const auto& prim = j["meshes"][0]["primitives"][0];
  EXPECT_EQ(prim["mode"], 4);
  const auto& ext = prim["extensions"][draco_ext];
  const auto& pos_acc = j["accessors"][prim["attributes"]["POSITION"].get<int>()];
  const auto& idx_acc = j["accessors"][prim["indices"].get<int>()];
  for (const auto* a : {&pos_acc, &idx_acc}) {
    EXPECT_FALSE(a->contains("bufferView"));
    EXPECT_FALSE(a->contains("byteOffset"));
  }
  const auto& view = j["bufferViews"][ext["bufferView"].get<int>()];
  EXPECT_EQ(view["buffer"], 0);
  EXPECT_EQ(j["buffers"][0]["byteLength"].get<size_t>(), view["byteLength"].get<size_t>());
  ASSERT_LE(view["byteOffset"].get<size_t>() + view["byteLength"].get<size_t>(), bin_len);

  // The Draco data, decoded as a loader would.
  draco::DecoderBuffer in;
  in.Init(g.data() + bin_at + 8 + view["byteOffset"].get<size_t>(),
          view["byteLength"].get<size_t>());
  draco::Decoder decoder;
  auto decoded = decoder.DecodeMeshFromBuffer(&in);
  ASSERT_TRUE(decoded.ok());
  const draco::Mesh& m = *decoded.value();
  EXPECT_EQ(m.num_faces(), t.triangles());
  EXPECT_EQ(pos_acc["count"].get<uint32_t>(), m.num_points());
  EXPECT_EQ(idx_acc["count"].get<uint32_t>(), 3 * m.num_faces());
  const auto* pos = m.GetAttributeByUniqueId(ext["attributes"]["POSITION"].get<uint32_t>());
  ASSERT_NE(pos, nullptr);
  EXPECT_EQ(pos->attribute_type(), draco::GeometryAttribute::POSITION);
  const auto* nrm = m.GetAttributeByUniqueId(ext["attributes"]["NORMAL"].get<uint32_t>());
  ASSERT_NE(nrm, nullptr);
  EXPECT_EQ(nrm->attribute_type(), draco::GeometryAttribute::NORMAL);

  // Every decoded point is an original vertex to within the quantization (automatic bits:
  // step <= voxel / 32), inside the accessor's min/max; faces still face up.
  std::map<std::array<int64_t, 2>, std::vector<Eigen::Vector3f>> grid;  // 0.5 m buckets
  for (const auto& p : t.positions)
    grid[{std::llround(p.x() / 0.5), std::llround(p.y() / 0.5)}].push_back(p);
  std::vector<Eigen::Vector3f> dp(m.num_points());
  for (uint32_t i = 0; i < m.num_points(); ++i) {
    pos->GetMappedValue(draco::PointIndex(i), dp[i].data());
    double best = INFINITY;
    const int64_t gx = std::llround(dp[i].x() / 0.5), gy = std::llround(dp[i].y() / 0.5);
    for (int64_t ax = gx - 1; ax <= gx + 1; ++ax)
      for (int64_t ay = gy - 1; ay <= gy + 1; ++ay)
        for (const auto& q : grid[{ax, ay}]) best = std::min(best, double((q - dp[i]).norm()));
    ASSERT_LT(best, kVoxel / 32) << i;
    for (int a = 0; a < 3; ++a) {
      ASSERT_GE(dp[i][a], pos_acc["min"][a].get<float>());
      ASSERT_LE(dp[i][a], pos_acc["max"][a].get<float>());
    }
  }
  // Slivers cut at the tile's edges may collapse, or even flip, when quantized; every
  // other face still faces up.
  const double step = kVoxel / 32;
  const MercatorRect tb = TileBounds(child[0]);
  const auto on_border = [&](const Eigen::Vector3f& q) {
    const Eigen::Vector2d mq = ToMercator(frame, t.origin_map + q.cast<double>());
    return std::min({mq.x() - tb.x0, tb.x1 - mq.x(), mq.y() - tb.y0, tb.y1 - mq.y()}) < 2 * step;
  };
  int slivers = 0;
  for (draco::FaceIndex f(0); f < m.num_faces(); ++f) {
    const auto& face = m.face(f);
    const Eigen::Vector3f& a = dp[face[0].value()];
    const Eigen::Vector3f e1 = dp[face[1].value()] - a, e2 = dp[face[2].value()] - a;
    const double up = e1.cross(e2).cast<double>().dot(kPlaneNormal);
    if (up > step * std::max(e1.norm(), e2.norm())) continue;
    ++slivers;
    ASSERT_TRUE(on_border(a) || on_border(a + e1) || on_border(a + e2)) << f.value();
  }
  std::printf("%d slivers at the tile's edges\n", slivers);
  EXPECT_LT(slivers, int(m.num_faces() / 20));

  // The node: ENU up is glTF +Y, north is -Z; the origin in the extras.
  const auto& node = j["nodes"][j["scenes"][j["scene"].get<int>()]["nodes"][0].get<int>()];
  const auto mat = node["matrix"].get<std::vector<double>>();
  ASSERT_EQ(mat.size(), 16u);
  const Eigen::Matrix4d M = Eigen::Map<const Eigen::Matrix4d>(mat.data());  // column-major
  EXPECT_TRUE((M * Eigen::Vector4d(0, 0, 1, 0)).isApprox(Eigen::Vector4d(0, 1, 0, 0)));
  EXPECT_TRUE((M * Eigen::Vector4d(0, 1, 0, 0)).isApprox(Eigen::Vector4d(0, 0, -1, 0)));
  EXPECT_TRUE((M * Eigen::Vector4d(1, 0, 0, 0)).isApprox(Eigen::Vector4d(1, 0, 0, 0)));
  const Eigen::Matrix3d R = M.topLeftCorner<3, 3>();
  EXPECT_NEAR(R.determinant(), 1.0, 1e-12);  // keeps the winding
  const auto& x = node["extras"];
  EXPECT_EQ(x["tile"], nlohmann::json::array({child[0].z, child[0].x, child[0].y}));
  EXPECT_DOUBLE_EQ(x["origin_enu_m"][0].get<double>(), t.origin_map.x());
  EXPECT_DOUBLE_EQ(x["origin_lat_deg"].get<double>(), t.origin_lat_deg);
  EXPECT_DOUBLE_EQ(x["origin_lon_deg"].get<double>(), t.origin_lon_deg);
  EXPECT_NEAR(x["origin_lat_deg"].get<double>(), 42.2, 1e-3);
  EXPECT_EQ(j["asset"]["extras"], x);

  // Without normals: POSITION only.
  MeshOptions no_normals;
  no_normals.normals = false;
  auto plain = EncodeMeshGlb(t, child[0], no_normals);
  ASSERT_TRUE(plain.ok());
  const auto pj = nlohmann::json::parse(plain->substr(20, U32(*plain, 12)));
  EXPECT_FALSE(pj["meshes"][0]["primitives"][0]["attributes"].contains("NORMAL"));

  // Errors.
  EXPECT_FALSE(EncodeMeshGlb(MeshTile{}, TileId{}).ok());
  EXPECT_FALSE(EncodeMeshGlb(t, child[1]).ok());
}

}  // namespace
}  // namespace strata::mapping
