/// @file leaf_codec.h
/// @brief TSDF leaf nodes as bytes: the deltas and checkpoints of the store.
///
/// One leaf record (4,172 bytes, little-endian): origin x, y, z (3 x int32), the active
/// mask (512 bits, 64 bytes, bit i = voxel offset i), 512 float32 distances, 512 float32
/// weights (inactive voxels hold the background values). A delta is the records of the
/// changed leaves after the version, sorted by origin (x, then y, then z); its hash is
/// SHA-256 over their concatenation.
#pragma once

#include <string>
#include <vector>

#include "strata/mapping/tsdf_volume.h"
#include "strata/mapping/version.h"
#include "strata/result.h"

struct evp_md_ctx_st;  // OpenSSL's EVP_MD_CTX

namespace strata::mapping {

inline constexpr size_t kLeafRecordBytes = 12 + 64 + 512 * 4 * 2;

/// The records of `leaves` (sorted origins) of `volume`; a leaf missing from the volume
/// is encoded as all inactive.
std::vector<std::string> EncodeLeaves(const TsdfVolume& volume,
                                      const std::vector<openvdb::Coord>& leaves);

/// SHA-256 over the records in order.
Digest DeltaHash(const std::vector<std::string>& records);

/// DeltaHash fed a chunk of records at a time, so that a delta need not be held whole.
class DeltaHasher {
 public:
  DeltaHasher();
  ~DeltaHasher();
  DeltaHasher(const DeltaHasher&) = delete;
  DeltaHasher& operator=(const DeltaHasher&) = delete;
  void Add(const std::vector<std::string>& records);
  void Add(const std::string& record);
  /// The hash of everything added; the hasher is spent after it (Add or Finish again
  /// throws std::logic_error).
  Digest Finish();

 private:
  void CheckNotFinished() const;
  ::evp_md_ctx_st* ctx_;
  bool finished_ = false;
};

/// Writes one record into `volume` (replacing the leaf). Errors: kCorrupt (size).
Result<void> ApplyLeafRecord(const std::string& record, TsdfVolume& volume);

/// Origin of a record (no checks beyond the size).
openvdb::Coord RecordOrigin(const std::string& record);

/// The storage form of a record: origin, mask, then only the active voxels' distances
/// and weights (inactive voxels always hold the background values), byte-shuffled and
/// zlib-compressed.
std::string PackRecord(const std::string& record);
/// Back to the canonical record, given the volume's background distance (truncation).
/// Errors: kCorrupt.
Result<std::string> UnpackRecord(const void* data, size_t size, float background_sdf);

/// A decoded leaf, ready for TsdfVolume::SetLeaf.
struct LeafData {
  openvdb::Coord origin;
  uint64_t active[8];
  float sdf[512], weight[512];
};
/// UnpackRecord straight into `out` (no intermediate record; what reconstruction uses).
/// Errors: kCorrupt (does not decompress, wrong size, origin not a multiple of 8).
Result<void> UnpackLeaf(const void* data, size_t size, float background_sdf, LeafData& out);

}  // namespace strata::mapping
