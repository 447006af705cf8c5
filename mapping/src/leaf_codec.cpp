#include "strata/mapping/leaf_codec.h"

#include <cstring>

namespace strata::mapping {
namespace {

void PutI32(std::string& s, int32_t v) {
  for (int k = 0; k < 4; ++k) s += static_cast<char>((static_cast<uint32_t>(v) >> (8 * k)) & 0xFF);
}
int32_t GetI32(const char* p) {
  uint32_t v = 0;
  for (int k = 0; k < 4; ++k) v |= uint32_t{static_cast<uint8_t>(p[k])} << (8 * k);
  return static_cast<int32_t>(v);
}

}  // namespace

std::vector<std::string> EncodeLeaves(const TsdfVolume& volume,
                                      const std::vector<openvdb::Coord>& leaves) {
  static_assert(sizeof(float) == 4, "float32 records");
  std::vector<std::string> out;
  out.reserve(leaves.size());
  uint64_t active[8];
  float sdf[512], weight[512];
  for (const auto& origin : leaves) {
    volume.GetLeaf(origin, active, sdf, weight);
    std::string r;
    r.reserve(kLeafRecordBytes);
    PutI32(r, origin.x());
    PutI32(r, origin.y());
    PutI32(r, origin.z());
    for (uint64_t word : active) {
      for (int k = 0; k < 8; ++k) r += static_cast<char>((word >> (8 * k)) & 0xFF);
    }
    // Little-endian hosts only (x86-64, arm64): floats are copied as they are.
    r.append(reinterpret_cast<const char*>(sdf), sizeof sdf);
    r.append(reinterpret_cast<const char*>(weight), sizeof weight);
    out.push_back(std::move(r));
  }
  return out;
}

Digest DeltaHash(const std::vector<std::string>& records) {
  std::string all;
  for (const auto& r : records) all += r;
  return Sha256(all.data(), all.size());
}

openvdb::Coord RecordOrigin(const std::string& r) {
  return {GetI32(r.data()), GetI32(r.data() + 4), GetI32(r.data() + 8)};
}

Result<void> ApplyLeafRecord(const std::string& r, TsdfVolume& volume) {
  if (r.size() != kLeafRecordBytes) {
    return MakeError(ErrorCode::kCorrupt, "leaf record of " + std::to_string(r.size()) +
                                              " bytes (expected " +
                                              std::to_string(kLeafRecordBytes) + ")");
  }
  const openvdb::Coord origin = RecordOrigin(r);
  if ((origin.x() & 7) || (origin.y() & 7) || (origin.z() & 7)) {
    return MakeError(ErrorCode::kCorrupt, "leaf record origin is not a multiple of 8");
  }
  uint64_t active[8];
  for (int w = 0; w < 8; ++w) {
    active[w] = 0;
    for (int k = 0; k < 8; ++k)
      active[w] |= uint64_t{static_cast<uint8_t>(r[12 + 8 * w + k])} << (8 * k);
  }
  float sdf[512], weight[512];
  std::memcpy(sdf, r.data() + 76, sizeof sdf);
  std::memcpy(weight, r.data() + 76 + sizeof sdf, sizeof weight);
  volume.SetLeaf(origin, active, sdf, weight);
  return {};
}

}  // namespace strata::mapping
