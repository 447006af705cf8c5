#include "strata/mapping/leaf_codec.h"

#include <openssl/evp.h>
#include <zlib.h>

#include <cstring>
#include <stdexcept>
#include <vector>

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

DeltaHasher::DeltaHasher() : ctx_(EVP_MD_CTX_new()) {
  EVP_DigestInit_ex(ctx_, EVP_sha256(), nullptr);
}
DeltaHasher::~DeltaHasher() { EVP_MD_CTX_free(ctx_); }

void DeltaHasher::CheckNotFinished() const {
  if (finished_) throw std::logic_error("DeltaHasher used after Finish");
}

void DeltaHasher::Add(const std::vector<std::string>& records) {
  CheckNotFinished();
  for (const auto& r : records) EVP_DigestUpdate(ctx_, r.data(), r.size());
}

void DeltaHasher::Add(const std::string& record) {
  CheckNotFinished();
  EVP_DigestUpdate(ctx_, record.data(), record.size());
}

Digest DeltaHasher::Finish() {
  CheckNotFinished();
  finished_ = true;
  Digest d{};
  unsigned int len = 0;
  EVP_DigestFinal_ex(ctx_, d.data(), &len);
  return d;
}

Digest DeltaHash(const std::vector<std::string>& records) {
  // SHA-256 of the concatenation, fed record by record.
  DeltaHasher h;
  h.Add(records);
  return h.Finish();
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

namespace {

/// Byte shuffle of `n` 4-byte values (all first bytes, then all second bytes, ...): the
/// exponent bytes of nearby floats repeat, which deflate then finds (as Blosc's filter).
std::string Shuffle(const std::string& v) {
  const size_t n = v.size() / 4;
  std::string out(v.size(), '\0');
  for (size_t i = 0; i < n; ++i) {
    for (size_t b = 0; b < 4; ++b) out[b * n + i] = v[4 * i + b];
  }
  return out;
}

std::string Unshuffle(const char* v, size_t bytes) {
  const size_t n = bytes / 4;
  std::string out(bytes, '\0');
  for (size_t i = 0; i < n; ++i) {
    for (size_t b = 0; b < 4; ++b) out[4 * i + b] = v[b * n + i];
  }
  return out;
}

}  // namespace

std::string PackRecord(const std::string& r) {
  std::string packed(r, 0, 76);  // origin + mask
  std::string values;
  for (int block = 0; block < 2; ++block) {  // distances, then weights
    const char* v = r.data() + 76 + block * 2048;
    for (int i = 0; i < 512; ++i) {
      if ((static_cast<uint8_t>(r[12 + i / 8]) >> (i % 8)) & 1u) values.append(v + 4 * i, 4);
    }
  }
  packed += Shuffle(values);
  uLongf n = compressBound(packed.size());
  std::string out(n, '\0');
  compress2(reinterpret_cast<Bytef*>(out.data()), &n, reinterpret_cast<const Bytef*>(packed.data()),
            packed.size(), Z_BEST_SPEED);
  out.resize(n);
  return out;
}

Result<std::string> UnpackRecord(const void* data, size_t size, float background_sdf) {
  std::string packed(kLeafRecordBytes, '\0');
  uLongf n = packed.size();
  if (uncompress(reinterpret_cast<Bytef*>(packed.data()), &n, static_cast<const Bytef*>(data),
                 size) != Z_OK ||
      n < 76) {
    return MakeError(ErrorCode::kCorrupt, "stored leaf does not decompress");
  }
  packed.resize(n);
  int active = 0;
  for (int i = 0; i < 512; ++i)
    active += (static_cast<uint8_t>(packed[12 + i / 8]) >> (i % 8)) & 1u;
  if (n != 76 + size_t(active) * 8)
    return MakeError(ErrorCode::kCorrupt, "stored leaf has the wrong size for its mask");
  const std::string values = Unshuffle(packed.data() + 76, packed.size() - 76);
  std::string r(packed, 0, 76);
  r.resize(kLeafRecordBytes);
  const float zero = 0.0f;
  size_t at = 0;
  for (int block = 0; block < 2; ++block) {
    char* dst = r.data() + 76 + block * 2048;
    const float bg = block == 0 ? background_sdf : zero;
    for (int i = 0; i < 512; ++i) {
      if ((static_cast<uint8_t>(r[12 + i / 8]) >> (i % 8)) & 1u) {
        std::memcpy(dst + 4 * i, values.data() + at, 4);
        at += 4;
      } else {
        std::memcpy(dst + 4 * i, &bg, 4);
      }
    }
  }
  return r;
}

Result<void> UnpackLeaf(const void* data, size_t size, float background_sdf, LeafData& out) {
  // Decompressed: 76 bytes of origin and mask, then the active values byte-shuffled.
  thread_local std::vector<unsigned char> packed(kLeafRecordBytes);
  uLongf n = packed.size();
  if (uncompress(packed.data(), &n, static_cast<const Bytef*>(data), size) != Z_OK || n < 76)
    return MakeError(ErrorCode::kCorrupt, "stored leaf does not decompress");
  const char* p = reinterpret_cast<const char*>(packed.data());
  out.origin = openvdb::Coord(GetI32(p), GetI32(p + 4), GetI32(p + 8));
  if ((out.origin.x() & 7) || (out.origin.y() & 7) || (out.origin.z() & 7))
    return MakeError(ErrorCode::kCorrupt, "stored leaf origin is not a multiple of 8");
  size_t active = 0;
  for (int w = 0; w < 8; ++w) {
    uint64_t word = 0;
    for (int k = 0; k < 8; ++k) word |= uint64_t{packed[12 + 8 * w + k]} << (8 * k);
    out.active[w] = word;
    active += static_cast<size_t>(__builtin_popcountll(word));
  }
  if (n != 76 + active * 8)
    return MakeError(ErrorCode::kCorrupt, "stored leaf has the wrong size for its mask");
  // Unshuffle: byte b of value i is at 76 + b * count + i, count = 2 * active.
  const size_t count = 2 * active;
  const unsigned char* v = packed.data() + 76;
  size_t at = 0;
  for (int block = 0; block < 2; ++block) {
    float* dst = block == 0 ? out.sdf : out.weight;
    const float bg = block == 0 ? background_sdf : 0.0f;
    for (int i = 0; i < 512; ++i) {
      if ((out.active[i >> 6] >> (i & 63)) & 1u) {
        const uint32_t bits = uint32_t{v[at]} | uint32_t{v[count + at]} << 8 |
                              uint32_t{v[2 * count + at]} << 16 | uint32_t{v[3 * count + at]} << 24;
        std::memcpy(dst + i, &bits, 4);
        ++at;
      } else {
        dst[i] = bg;
      }
    }
  }
  return {};
}

}  // namespace strata::mapping
