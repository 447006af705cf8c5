/// @file store.h
/// @brief The map store: site config, versions, TSDF deltas and checkpoints.
///
/// Store is the interface (a shared server-side database can implement it later);
/// OpenSqliteStore is the embedded default: DIR/store.sqlite (WAL mode, one file per
/// site) and DIR/site.key (the site's Ed25519 private key, mode 0600). A version and its
/// rows commit in one transaction; one writer process at a time (DIR/writer.lock).
#pragma once

#include <array>
#include <cstdint>
#include <functional>
#include <memory>
#include <optional>
#include <string>
#include <vector>

#include "strata/core/tiles.h"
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
  TsdfOptions tsdf;
  int checkpoint_every = 10;  ///< a full checkpoint every N versions
};

/// One product tile as a version wrote it (DESIGN.md section 9): the tile at version N is
/// the newest row with version <= N.
struct TileRow {
  std::string layer;  ///< "dem" (dem_tile.h PackDemTile), "mesh" (GLB)
  TileId id;
  int64_t version = 0;  ///< the version that wrote it (set by the store on commit)
  Digest hash{};        ///< SHA-256 of `data`: the tile's ETag
  std::string data;     ///< empty: the version removed the tile (nothing observed any more)
};

/// A scan's identity: the first 16 bytes of the SHA-256 of its vehicle's id and its
/// record's bytes (scan_loop.h ScanKeyOf). The same ping brought again, by another log
/// that holds it too or by an upload sent twice, has the same key.
using ScanKey = std::array<uint8_t, 16>;

/// A scan the map holds: its key and its time (by which the store finds the keys a log's
/// time span may meet).
struct ScanId {
  double t_s = 0;
  ScanKey key{};
};

/// A scan's key and the version that integrated it.
struct StoredScan {
  ScanKey key{};
  int64_t version = 0;
};

/// tiles_hash of a version (version.h): SHA-256 over its rows sorted by (layer, z, x, y),
/// each as the layer's UTF-8 bytes, one 0 byte, z, x and y as 4-byte little-endian
/// integers, then the row's 32-byte hash. All zero bytes for a version without rows.
Digest TilesHash(std::vector<TileRow> rows);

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
  /// `tiles` are the version's product rows (their hashes are filled in; tiles_hash is
  /// computed from them); `scans` the identities of the scans it integrated (ScanKeys
  /// finds them for later ingests, which leave those scans out).
  virtual Result<VersionRecord> Commit(VersionRecord meta, const TsdfVolume& volume,
                                       const ChangeSet& changes, std::vector<TileRow> tiles,
                                       const std::vector<ScanId>& scans) = 0;
  Result<VersionRecord> Commit(VersionRecord meta, const TsdfVolume& volume,
                               const ChangeSet& changes, std::vector<TileRow> tiles) {
    return Commit(std::move(meta), volume, changes, std::move(tiles), {});
  }
  Result<VersionRecord> Commit(VersionRecord meta, const TsdfVolume& volume,
                               const ChangeSet& changes) {
    return Commit(std::move(meta), volume, changes, {}, {});
  }
  /// The scans committed with times in [t0_s, t1_s], with their versions (versions of
  /// stores before schema version 3 have none).
  virtual Result<std::vector<StoredScan>> ScanKeys(double t0_s, double t1_s) const = 0;
  /// The newest version's id, 0 if none: cheap (one indexed row), for polling.
  virtual Result<int64_t> LatestId() const = 0;
  /// The grid exactly as it was after committing `version` (0 = empty), into `out`
  /// (which must be empty and have the site's TSDF settings). Errors: kNotFound, kCorrupt.
  virtual Result<void> Reconstruct(int64_t version, TsdfVolume& out) const = 0;
  /// Calls `f` with each uncompressed leaf record of a version's delta, sorted
  /// (leaf_codec.h), one at a time (a delta can be hundreds of MB); stops at the first
  /// error, its own or `f`'s. Errors: kCorrupt (a row that does not decode or read).
  virtual Result<void> ForEachDeltaRecord(
      int64_t version, const std::function<Result<void>(const std::string&)>& f) const = 0;

  /// The tile of `layer` as of `version`: the newest row with version <= `version`;
  /// nullopt if there is none or it was removed.
  virtual Result<std::optional<TileRow>> Tile(const std::string& layer, const TileId& id,
                                              int64_t version) const = 0;
  /// The rows `version` wrote, sorted by (layer, z, x, y); `with_data` false leaves `data`
  /// empty (for change lists), but a removal is then told by `removed`.
  struct RowInfo {
    TileRow row;
    bool removed = false;
  };
  virtual Result<std::vector<RowInfo>> TilesOfVersion(int64_t version, bool with_data) const = 0;
  /// The tiles of `layer` at zoom `z` ever written (any version): their index range,
  /// nullopt if none. The site's footprint at that zoom.
  virtual Result<std::optional<TileRange>> TileExtent(const std::string& layer, int z) const = 0;
};

enum class OpenMode { kRead, kWrite };

/// Creates the store in `dir` (which must not hold one) with a new site key.
Result<std::unique_ptr<Store>> CreateSqliteStore(const std::string& dir, const SiteSettings& site);
/// Opens an existing store. kWrite takes the writer lock: kConflict if another process
/// holds it. Errors: kNotFound (no store), kUnsupported (newer schema), kCorrupt.
Result<std::unique_ptr<Store>> OpenSqliteStore(const std::string& dir, OpenMode mode);

}  // namespace strata::mapping
