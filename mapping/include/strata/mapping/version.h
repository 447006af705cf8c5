/// @file version.h
/// @brief A committed batch of integrations, its canonical encoding and its hash chain.
///
/// hash = SHA-256(parent_hash || delta_hash || tiles_hash || canonical metadata), the
/// three hashes as 32 raw bytes each (zero bytes for a missing parent or no tiles), and
/// the canonical metadata as the UTF-8 text CanonicalMetadata() returns:
///
///     strata-version-v1\n
///     id=<decimal>\n  parent=<decimal, 0 = none>\n
///     commit_time_s=<%.17g>\n  data_t0_s=<%.17g>\n  data_t1_s=<%.17g>\n
///     vehicle=<text>\n  log_name=<text>\n  log_sha256=<hex>\n
///     software=<text>\n  parameters=<text>\n  calibration=<text>\n
///     pings=<decimal>\n  points=<decimal>\n  rejected=<decimal>\n
///     bbox=<min x> <min y> <min z> <max x> <max y> <max z>\n   (voxel index space)
///     leaves=<decimal>\n
///
/// in this order, one key per line, text with '\\' -> "\\\\" and newline -> "\\n".
/// delta_hash is over the version's changed leaves, uncompressed, in sorted order
/// (leaf_codec.h); tiles_hash over the version's tile rows (store.h TilesHash). The hash
/// is signed with the site's Ed25519 key (signing.h).
#pragma once

#include <array>
#include <cstdint>
#include <string>

namespace strata::mapping {

/// 32-byte SHA-256 digest.
using Digest = std::array<uint8_t, 32>;

/// SHA-256 of bytes (OpenSSL).
Digest Sha256(const void* data, size_t size);
/// Lower-case hex of a digest (64 characters), and back (false if malformed).
std::string ToHex(const Digest& d);
bool FromHex(const std::string& hex, Digest& out);

struct VersionRecord {
  int64_t id = 0;
  int64_t parent = 0;  ///< 0 for the first version
  double commit_time_s = 0;
  double data_t0_s = 0, data_t1_s = 0;
  std::string vehicle, log_name, log_sha256;
  std::string software, parameters, calibration;  ///< how it was made (JSON texts)
  uint64_t pings = 0, points = 0, rejected = 0;
  std::array<int32_t, 6> bbox{};  ///< changed voxels, index space: min xyz, max xyz
  uint64_t leaves = 0;            ///< changed leaf nodes
  Digest delta_hash{}, tiles_hash{}, hash{};
  std::string signature;  ///< Ed25519 over `hash`, 64 raw bytes
};

/// The canonical metadata text (see the file comment).
std::string CanonicalMetadata(const VersionRecord& v);

/// hash = SHA-256(parent_hash || delta_hash || tiles_hash || CanonicalMetadata(v)).
Digest ComputeVersionHash(const Digest& parent_hash, const VersionRecord& v);

}  // namespace strata::mapping
