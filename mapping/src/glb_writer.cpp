// EncodeMeshGlb (mesh_tile.h): Draco compression and the GLB container.
#include <draco/compression/decode.h>
#include <draco/compression/encode.h>
#include <draco/mesh/mesh.h>

#include <algorithm>
#include <array>
#include <cmath>
#include <nlohmann/json.hpp>

#include "strata/mapping/mesh_tile.h"

namespace strata::mapping {
namespace {

using nlohmann::json;

// glTF 2.0 constants (section 3.6.2.2 accessor component types; 4.4 GLB).
constexpr int kFloat = 5126, kUnsignedShort = 5123, kUnsignedInt = 5125;
constexpr int kTriangles = 4;
constexpr uint32_t kGlbMagic = 0x46546C67;  // "glTF"
constexpr uint32_t kChunkJson = 0x4E4F534A, kChunkBin = 0x004E4942;
constexpr const char* kDraco = "KHR_draco_mesh_compression";

/// Bits for a quantization step of at most voxel / 32 over the positions' extent.
int AutoPositionBits(const MeshTile& mesh) {
  Eigen::Vector3f lo = mesh.positions.front(), hi = lo;
  for (const auto& p : mesh.positions) lo = lo.cwiseMin(p), hi = hi.cwiseMax(p);
  const double extent = (hi - lo).maxCoeff(), step = mesh.voxel_m / 32;
  if (!(step > 0) || !(extent > 0)) return 16;
  const int bits = static_cast<int>(std::ceil(std::log2(extent / step + 1)));
  return std::clamp(bits, 8, 24);
}

/// Adds a float3 attribute with one value per point (identity mapping); returns its id.
int AddAttribute(draco::Mesh& dm, draco::GeometryAttribute::Type type,
                 const std::vector<Eigen::Vector3f>& values) {
  draco::GeometryAttribute att;
  att.Init(type, nullptr, 3, draco::DT_FLOAT32, false, sizeof(float) * 3, 0);
  const int id = dm.AddAttribute(att, /*identity_mapping=*/true, values.size());
  for (size_t i = 0; i < values.size(); ++i)
    dm.attribute(id)->SetAttributeValue(draco::AttributeValueIndex(i), values[i].data());
  return id;
}

/// The node matrix (column-major, glTF 2.0 section 3.5.3): (x, y, z)_gltf = (e, u, -n).
json EnuToGltfMatrix() {
  return json::array({1, 0, 0, 0, /**/ 0, 0, -1, 0, /**/ 0, 1, 0, 0, /**/ 0, 0, 0, 1});
}

void AppendU32(std::string& s, uint32_t v) {
  const char b[4] = {char(v & 0xFF), char((v >> 8) & 0xFF), char((v >> 16) & 0xFF),
                     char((v >> 24) & 0xFF)};
  s.append(b, 4);
}

/// The checks of EncodeMeshGlb's arguments, in order; the first that fails is the error.
Result<void> CheckMesh(const MeshTile& mesh, const TileId& id, const MeshOptions& config) {
  std::string why;
  if (!config.IsValid(&why)) return MakeError(ErrorCode::kInvalidArgument, "mesh config: " + why);
  if (!IsValidTile(id) || !(id == mesh.id))
    return MakeError(ErrorCode::kInvalidArgument,
                     "GLB: tile " + id.ToString() + " is invalid or not the mesh's");
  if (mesh.empty())
    return MakeError(ErrorCode::kInvalidArgument, "GLB: empty mesh " + id.ToString());
  if (mesh.indices.size() % 3 != 0 ||
      *std::max_element(mesh.indices.begin(), mesh.indices.end()) >= mesh.positions.size())
    return MakeError(ErrorCode::kInvalidArgument, "GLB: bad triangle indices");
  for (const auto& p : mesh.positions)
    if (!p.allFinite()) return MakeError(ErrorCode::kInvalidArgument, "GLB: non-finite position");
  if (!mesh.normals.empty() && mesh.normals.size() != mesh.positions.size())
    return MakeError(ErrorCode::kInvalidArgument, "GLB: one normal per vertex needed");
  return {};
}

/// The Draco side of a GLB: the mesh handed to Draco, its compressed bytes, and what the
/// decoder makes of them (the accessors must describe that).
struct DracoPayload {
  draco::Mesh dm;
  int pos_id = -1, nrm_id = -1;  // attribute ids in dm
  draco::EncoderBuffer encoded;
  uint32_t pos_uid = 0;                // POSITION's unique id
  uint32_t n_points = 0, n_faces = 0;  // of the decoded mesh
  std::array<float, 3> lo{INFINITY, INFINITY, INFINITY}, hi{-INFINITY, -INFINITY, -INFINITY};
};

/// 1. Draco mesh: positions (and normals) per point, faces of point indices; encoded with
/// edgebreaker at the configured (or automatic) quantization into `d.encoded`.
Result<void> EncodeDraco(const MeshTile& mesh, const MeshOptions& config, bool normals,
                         DracoPayload& d) {
  draco::Mesh& dm = d.dm;
  dm.set_num_points(static_cast<uint32_t>(mesh.positions.size()));
  d.pos_id = AddAttribute(dm, draco::GeometryAttribute::POSITION, mesh.positions);
  d.nrm_id = normals ? AddAttribute(dm, draco::GeometryAttribute::NORMAL, mesh.normals) : -1;
  for (size_t f = 0; f < mesh.indices.size(); f += 3) {
    dm.AddFace({draco::PointIndex(mesh.indices[f]), draco::PointIndex(mesh.indices[f + 1]),
                draco::PointIndex(mesh.indices[f + 2])});
  }
  draco::Encoder encoder;
  encoder.SetEncodingMethod(draco::MESH_EDGEBREAKER_ENCODING);
  encoder.SetAttributeQuantization(
      draco::GeometryAttribute::POSITION,
      config.draco_position_bits ? config.draco_position_bits : AutoPositionBits(mesh));
  if (normals)
    encoder.SetAttributeQuantization(draco::GeometryAttribute::NORMAL, config.draco_normal_bits);
  if (const draco::Status s = encoder.EncodeMeshToBuffer(dm, &d.encoded); !s.ok())
    return MakeError(ErrorCode::kInternal, std::string("Draco encode: ") + s.error_msg());
  return {};
}

/// 2. The accessors must match the decompressed data (KHR_draco_mesh_compression,
/// "accessors"; Draco may reorder and split vertices): decodes `d.encoded` and records its
/// point and face counts and the bounds of its positions.
Result<void> DescribeDecoded(DracoPayload& d) {
  draco::DecoderBuffer in;
  in.Init(d.encoded.data(), d.encoded.size());
  draco::Decoder decoder;
  auto decoded = decoder.DecodeMeshFromBuffer(&in);
  if (!decoded.ok())
    return MakeError(ErrorCode::kInternal,
                     std::string("Draco decode: ") + decoded.status().error_msg());
  const draco::Mesh& out = *decoded.value();
  d.pos_uid = d.dm.attribute(d.pos_id)->unique_id();
  const draco::PointAttribute* pos = out.GetAttributeByUniqueId(d.pos_uid);
  if (!pos) return MakeError(ErrorCode::kInternal, "Draco: POSITION lost");
  for (uint32_t i = 0; i < out.num_points(); ++i) {
    std::array<float, 3> v;
    pos->GetMappedValue(draco::PointIndex(i), v.data());
    for (int a = 0; a < 3; ++a)
      d.lo[a] = std::min(d.lo[a], v[a]), d.hi[a] = std::max(d.hi[a], v[a]);
  }
  d.n_points = out.num_points();
  d.n_faces = out.num_faces();
  return {};
}

/// The extras of the node and the asset: where the tile is and what its positions mean.
json TileExtras(const MeshTile& mesh, const TileId& id) {
  json extras = json::object();
  extras["origin_enu_m"] = {mesh.origin_map.x(), mesh.origin_map.y(), mesh.origin_map.z()};
  extras["origin_lon_deg"] = mesh.origin_lon_deg;
  extras["origin_lat_deg"] = mesh.origin_lat_deg;
  extras["origin_h_m"] = mesh.origin_h_m;
  extras["tile"] = {id.z, id.x, id.y};
  extras["site_origin"] = {{"lat_deg", mesh.site_origin.lat_deg},
                           {"lon_deg", mesh.site_origin.lon_deg},
                           {"height_m", mesh.site_origin.height_m}};
  extras["frame"] = "site ENU axes, metres, relative to origin_enu_m";
  extras["voxel_m"] = mesh.voxel_m;
  return extras;
}

/// 3. glTF JSON (glTF 2.0 sections 3.2-3.7; KHR_draco_mesh_compression "glTF Schema
/// Updates": attributes name Draco unique ids, accessors have no bufferView).
json GltfJson(const MeshTile& mesh, const TileId& id, bool normals, const DracoPayload& d) {
  const uint32_t n_points = d.n_points;
  json accessors = json::array();
  json attributes, draco_attributes;
  accessors.push_back({{"componentType", kFloat},
                       {"count", n_points},
                       {"type", "VEC3"},
                       {"min", d.lo},
                       {"max", d.hi}});
  attributes["POSITION"] = 0;
  draco_attributes["POSITION"] = d.pos_uid;
  if (normals) {
    accessors.push_back({{"componentType", kFloat}, {"count", n_points}, {"type", "VEC3"}});
    attributes["NORMAL"] = 1;
    draco_attributes["NORMAL"] = d.dm.attribute(d.nrm_id)->unique_id();
  }
  // Index 65535 is the primitive restart value, not allowed for UNSIGNED_SHORT indices.
  accessors.push_back({{"componentType", n_points <= 65535 ? kUnsignedShort : kUnsignedInt},
                       {"count", 3 * d.n_faces},
                       {"type", "SCALAR"}});
  const json extras = TileExtras(mesh, id);

  json primitive = json::object();
  primitive["attributes"] = attributes;
  primitive["indices"] = accessors.size() - 1;
  primitive["material"] = 0;
  primitive["mode"] = kTriangles;
  primitive["extensions"][kDraco] = {{"bufferView", 0}, {"attributes", draco_attributes}};
  json node = {{"mesh", 0}, {"matrix", EnuToGltfMatrix()}, {"extras", extras}};
  // The default glTF material is fully metallic (dark without an environment map).
  json material = json::object();
  material["pbrMetallicRoughness"] = {
      {"baseColorFactor", {0.8, 0.8, 0.8, 1.0}}, {"metallicFactor", 0.0}, {"roughnessFactor", 1.0}};
  const size_t bin_length = d.encoded.size();
  json gltf = json::object();
  gltf["asset"] = {{"version", "2.0"}, {"generator", "Strata mesh tiles"}, {"extras", extras}};
  gltf["extensionsUsed"] = json::array({kDraco});
  gltf["extensionsRequired"] = json::array({kDraco});
  gltf["scene"] = 0;
  gltf["scenes"] = json::array({json{{"nodes", json::array({0})}}});
  gltf["nodes"] = json::array({node});
  gltf["materials"] = json::array({material});
  gltf["meshes"] = json::array({json{{"primitives", json::array({primitive})}}});
  gltf["accessors"] = accessors;
  gltf["bufferViews"] =
      json::array({json{{"buffer", 0}, {"byteOffset", 0}, {"byteLength", bin_length}}});
  gltf["buffers"] = json::array({json{{"byteLength", bin_length}}});
  return gltf;
}

/// 4. GLB (glTF 2.0 section 4.4): 12-byte header, JSON chunk padded with spaces, BIN chunk
/// padded with zeros, both to 4 bytes; little-endian.
std::string GlbBytes(const json& gltf, const draco::EncoderBuffer& encoded) {
  std::string text = gltf.dump();
  text.resize((text.size() + 3) & ~size_t{3}, ' ');
  std::string bin(encoded.data(), encoded.size());
  bin.resize((bin.size() + 3) & ~size_t{3}, '\0');
  std::string glb;
  glb.reserve(12 + 8 + text.size() + 8 + bin.size());
  AppendU32(glb, kGlbMagic);
  AppendU32(glb, 2);
  AppendU32(glb, static_cast<uint32_t>(12 + 8 + text.size() + 8 + bin.size()));
  AppendU32(glb, static_cast<uint32_t>(text.size()));
  AppendU32(glb, kChunkJson);
  glb += text;
  AppendU32(glb, static_cast<uint32_t>(bin.size()));
  AppendU32(glb, kChunkBin);
  glb += bin;
  return glb;
}

}  // namespace

Result<std::string> EncodeMeshGlb(const MeshTile& mesh, const TileId& id,
                                  const MeshOptions& config) {
  if (auto ok = CheckMesh(mesh, id, config); !ok) return ok.error();
  const bool normals = config.normals && !mesh.normals.empty();
  DracoPayload d;
  if (auto e = EncodeDraco(mesh, config, normals, d); !e) return e.error();
  if (auto e = DescribeDecoded(d); !e) return e.error();
  return GlbBytes(GltfJson(mesh, id, normals, d), d.encoded);
}

}  // namespace strata::mapping
