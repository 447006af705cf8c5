/// @file store.h
/// @brief The map store: site config, versions, TSDF deltas and checkpoints.
///
/// Store is the interface (a shared server-side database can implement it later);
/// OpenSqliteStore is the embedded default: DIR/store.sqlite (WAL mode, one file per
/// site) and DIR/site.key (the site's Ed25519 private key, mode 0600). A version and its
/// rows commit in one transaction; one writer process at a time (DIR/writer.lock).
#pragma once

#include <memory>
#include <optional>
#include <string>
#include <vector>

#include "strata/mapping/tsdf_volume.h"
#include "strata/mapping/version.h"
#include "strata/result.h"

namespace strata::mapping {

/// What a site is (DESIGN.md section 2 and 9).
struct SiteSettings {
  std::string name;
  double origin_lat_deg = 0, origin_lon_deg = 0, origin_h_m = 0;
  std::string vertical_datum;
  double water_level_m = 0;
  std::string projected_crs;
  TsdfConfig tsdf;
  int checkpoint_every = 10;  ///< a full checkpoint every N versions
};

class Store {
 public:
  virtual ~Store() = default;
  virtual const SiteSettings& site() const = 0;
  virtual std::string public_key_pem() const = 0;
  /// All versions, oldest first.
  virtual Result<std::vector<VersionRecord>> Versions() const = 0;
  /// The versions made from the log with this SHA-256 (hex).
  virtual Result<std::vector<VersionRecord>> VersionsOfLog(const std::string& log_sha256) const = 0;
  /// Commits `meta` (id, parent, delta/tiles hash, hash and signature are filled in) with
  /// the leaves `changes` names, read from `volume`; a checkpoint of every leaf each
  /// checkpoint_every versions. One transaction. Errors: kIo, kConflict (read-only).
  virtual Result<VersionRecord> Commit(VersionRecord meta, const TsdfVolume& volume,
                                       const ChangeSet& changes) = 0;
  /// The grid exactly as it was after committing `version` (0 = empty), into `out`
  /// (which must be empty and have the site's TSDF settings). Errors: kNotFound, kCorrupt.
  virtual Result<void> Reconstruct(int64_t version, TsdfVolume& out) const = 0;
  /// The uncompressed leaf records of a version's delta, sorted (leaf_codec.h).
  virtual Result<std::vector<std::string>> DeltaRecords(int64_t version) const = 0;
};

enum class OpenMode { kRead, kWrite };

/// Creates the store in `dir` (which must not hold one) with a new site key.
Result<std::unique_ptr<Store>> CreateSqliteStore(const std::string& dir, const SiteSettings& site);
/// Opens an existing store. kWrite takes the writer lock: kConflict if another process
/// holds it. Errors: kNotFound (no store), kUnsupported (newer schema), kCorrupt.
Result<std::unique_ptr<Store>> OpenSqliteStore(const std::string& dir, OpenMode mode);

}  // namespace strata::mapping
