/// @file fetch.h
/// @brief Mirroring a server's tiles into a directory (`strata fetch`): a bounding box
/// and zoom range of one layer, at the latest version or a pinned one.
///
/// Layout: OUT/{z}/{x}/{y}.{ext}, as `strata export tiles` writes it, so a mirror can be
/// served by any static file server. Beside it, OUT/.strata-fetch/ holds one line per
/// tile ("etag version") in `etags.tsv` and the request that made the mirror
/// (`manifest.json`).
///
/// Resumable and incremental: files are written to a temporary name and renamed, so an
/// interrupted run leaves only whole tiles; a tile already mirrored for a pinned version
/// (immutable on the server) is not requested again; for `latest`, each known tile is
/// requested with If-None-Match and a 304 keeps the file. A tile the server answers 204
/// (nothing observed there) is recorded and its stale file, if any, removed.
#pragma once

#include <array>
#include <cstdint>
#include <functional>
#include <string>

#include "strata/client/client.h"
#include "strata/result.h"

namespace strata::client {

struct FetchOptions {
  std::string layer = "dem";  ///< dem | mesh
  /// West, south, east, north (WGS84 degrees); empty = the layer's TileJSON bounds.
  std::optional<std::array<double, 4>> bbox;
  /// Zoom range, inclusive; unset = the layer's TileJSON maxzoom only.
  std::optional<int> min_zoom, max_zoom;
  std::string version = "latest";      ///< "latest" or a version id
  std::string format;                  ///< dem: png (default) | tif | f32; mesh: glb
  std::string encoding = "terrarium";  ///< dem png: terrarium | mapbox
  std::string out_dir;
  /// Refuse to start a mirror of more tiles than this (a typo in a bbox or zoom).
  uint64_t max_tiles = 1'000'000;
  /// False with a reason naming the field for a value out of range.
  bool IsValid(std::string* why) const;
};

struct FetchReport {
  uint64_t planned = 0;       ///< tiles in the bbox and zoom range
  uint64_t downloaded = 0;    ///< 200: written
  uint64_t not_modified = 0;  ///< 304: kept
  uint64_t kept = 0;          ///< pinned and already mirrored: not requested
  uint64_t empty = 0;         ///< 204: nothing observed there
  uint64_t bytes = 0;         ///< bytes written
  int64_t version = 0;        ///< the version mirrored (latest resolved at the start)
};

/// Progress: tiles done of planned.
using FetchProgress = std::function<void(uint64_t done, uint64_t planned)>;

/// Mirrors the tiles. `latest` is resolved once at the start and pinned for the whole
/// run (`v=N` on every request), so a mirror is of one version even if the server commits
/// another meanwhile; it is then cached per tile by ETag as a `latest` mirror.
/// Errors: a bad option (kInvalidArgument), the server's refusal of a tile (with its
/// z/x/y and message), or the transport's; tiles mirrored before the error are kept and
/// recorded, so running the same command again resumes.
Result<FetchReport> Fetch(Client& client, const FetchOptions& options,
                          const FetchProgress& progress = {});

}  // namespace strata::client
