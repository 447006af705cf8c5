/// @file tile_service.h
/// @brief The server's tile source (no HTTP in it, as Martin keeps its sources): a store's
/// versions and product rows, resolved to bytes with their media type and ETag, behind
/// an in-memory cache.
///
/// Thread-safe: every method may be called from any number of threads. The store is read
/// through a small pool of read-only connections, so readers never wait for the writer
/// (SQLite WAL) and the writer may be another process. What a version-pinned request
/// returns never changes, so its cache entries are kept until evicted by size.
#pragma once

#include <memory>
#include <mutex>
#include <optional>
#include <string>
#include <vector>

#include "strata/core/tiles.h"
#include "strata/mapping/dem_tile.h"
#include "strata/mapping/diff_products.h"
#include "strata/mapping/store.h"
#include "strata/mapping/verify.h"
#include "strata/mapping/volumes.h"
#include "strata/result.h"

namespace strata::server {

/// One response body: shared, immutable bytes, their media type and strong ETag.
struct Blob {
  std::shared_ptr<const std::string> data;
  std::string media_type;
  std::string etag;  ///< quoted, strong: "\"<hex>\""
};

struct ServiceOptions {
  size_t cache_bytes = size_t{256} << 20;  ///< tile bytes, decoded rows and row lookups
  int store_handles = 4;                   ///< read-only store connections
  size_t diff_cache_entries = 8;           ///< reconstructed version pairs for /api/v1/diff
  /// False with a reason naming the field for a value out of range (TileService::Open's).
  bool IsValid(std::string* why) const;
};

/// Where a layer's tiles are: zooms and the bounds of the native-zoom footprint.
struct LayerBounds {
  bool any = false;  ///< false until a version wrote a tile
  int min_zoom = 0, native_zoom = 0;
  MercatorRect mercator;
  double west = 0, south = 0, east = 0, north = 0;  ///< degrees
  /// Whether a tile is inside the bounds (any zoom).
  bool Inside(const TileId& t) const;
  /// Whether a tile is served: inside the bounds at a zoom no deeper than the native one
  /// (it is then served whole). Any other tile is answered 204 without a store look-up
  /// or a cache entry.
  bool Serves(const TileId& t) const;
};

enum class DemFormat { kPng, kGeoTiff, kF32 };
/// The diff products are mapping's (diff_products.h); these are the names server code uses.
using DiffFormat = mapping::DiffFormat;
using DiffReport = mapping::DiffReport;
using mapping::DiffColour;

class TileService {
 public:
  /// Opens `store_dir` read-only. Errors: the store's (kNotFound if there is none).
  static Result<std::unique_ptr<TileService>> Open(const std::string& store_dir,
                                                   const ServiceOptions& config = {});
  ~TileService();

  const mapping::SiteSettings& site() const;
  std::string public_key_pem() const;
  /// The newest committed version as of the last Poll() (0 = none).
  int64_t latest() const;
  /// Checks the store for versions committed since the last call, by this or another
  /// process; returns them, oldest first, and updates latest() and the bounds.
  Result<std::vector<mapping::VersionRecord>> Poll();

  LayerBounds Bounds(const std::string& layer) const;

  /// Versions with id > `after`, oldest first, at most `limit`.
  Result<std::vector<mapping::VersionRecord>> Versions(int64_t after, int limit) const;
  /// One version. Errors: kNotFound.
  Result<mapping::VersionRecord> Version(int64_t id) const;
  /// The tile rows a version wrote (without their bytes). Errors: kNotFound.
  Result<std::vector<mapping::Store::RowInfo>> Changes(int64_t id) const;

  /// A DEM tile as of `version` (1..latest()); nullopt outside the bounds (HTTP 204).
  /// Inside them a tile is always whole: one without a row is all nodata (float
  /// encodings) or the neighbour-filled encoding of nothing (PNG).
  /// Errors: kNotFound (version), kCorrupt (a stored row).
  Result<std::optional<Blob>> DemTile(const TileId& id, DemFormat format,
                                      mapping::DemEncoding encoding, int64_t version) const;
  /// A mesh tile (GLB) as of `version`; nullopt where there is none, and at once (no
  /// look-up) outside the mesh footprint and zooms.
  Result<std::optional<Blob>> MeshTile(const TileId& id, int64_t version) const;
  /// Height change from `from` to `to` in a DEM tile (mapping::EncodeDiffTile): float32
  /// (to - from, NaN where not observed in both) or a colour PNG (DiffColour), cached by
  /// the two rows' hashes. nullopt outside the bounds.
  Result<std::optional<Blob>> DiffTile(const TileId& id, DiffFormat format, int64_t from,
                                       int64_t to) const;
  /// Cut/fill over the site between two versions (mapping::DiffVersions: both
  /// reconstructed; the last few pairs are cached). Errors: kNotFound, the store's.
  Result<DiffReport> Diff(int64_t from, int64_t to) const;
  /// The hash chain, tile hashes and signatures (verify.h).
  mapping::VerifyReport Verify() const;
  /// The tile cache's size as counted against ServiceOptions::cache_bytes, and its entries.
  size_t cache_bytes() const;
  size_t cache_entries() const;

 private:
  struct Impl;
  explicit TileService(std::unique_ptr<Impl> impl);
  std::unique_ptr<Impl> impl_;
};

}  // namespace strata::server
