/// @file request_target.h
/// @brief Strict parsing of an HTTP request-target (origin-form path + query) and of the
/// tile coordinates in a tile route.
///
/// Socket-free and allocation-bounded, so that it can be fuzzed. Every rejection is an
/// Error the HTTP edge maps to a status:
///   - kInvalidArgument: the target, a coordinate or a tile route's query parameter is
///     malformed or out of range (400, as the server issue asks: a tile outside the tile
///     matrix, a zoom above kMaxZoom); the message names the field;
///   - kNotFound: well-formed, but no such resource (404): an extension the route does
///     not serve.
/// Error messages name the position and the rule, never the bytes of the target (a
/// misplaced token in a query string must not reach a log through an error).
#pragma once

#include <cstddef>
#include <map>
#include <optional>
#include <span>
#include <string>
#include <string_view>
#include <vector>

#include "strata/core/tiles.h"
#include "strata/result.h"

namespace strata::server {

/// Longest request-target accepted, in bytes (before decoding).
inline constexpr std::size_t kMaxTargetBytes = 4096;
/// Most path segments accepted.
inline constexpr std::size_t kMaxPathSegments = 32;
/// Most query parameters accepted.
inline constexpr std::size_t kMaxQueryParams = 32;

/// A parsed origin-form request-target (RFC 9112 section 3.2.1, RFC 3986 section 3).
struct Target {
  /// Percent-decoded path segments: "/tiles/dem/1/0/0.png" gives
  /// {"tiles", "dem", "1", "0", "0.png"}; "/" gives {}.
  std::vector<std::string> segments;
  /// Whether the path ended in '/' after at least one segment ("/a/b/"). The slash does
  /// not add an empty segment; routes decide whether "/a/b/" is "/a/b" or not found.
  bool trailing_slash = false;
  /// Percent-decoded query parameters ('+' is a space here, not in the path). A key
  /// without '=' has the value "".
  std::map<std::string, std::string, std::less<>> query;

  /// The value of query parameter `key`, if present.
  std::optional<std::string> Get(std::string_view key) const;
};

/// Parses a request-target such as "/tiles/dem/3/4/2.png?v=7".
///
/// Rules (all give kInvalidArgument):
///   - starts with '/' (origin-form only; no absolute-form, no '*'); at most
///     kMaxTargetBytes; no fragment ('#');
///   - raw bytes are RFC 3986 pchar (unreserved, sub-delims, ':', '@', '%'), plus '/' and
///     '?' in the query; no spaces, controls or non-ASCII bytes;
///   - every '%' is followed by two hex digits (either case);
///   - a decoded byte is printable ASCII (0x20..0x7e): no NUL or controls, and no
///     non-ASCII bytes, which also rules out overlong UTF-8 dots such as %c0%ae;
///   - a decoded segment holds no '/' or '\\' (%2f, %5c) and is not "." or ".." however
///     encoded (%2e%2e, %2E%2e, .%2e);
///   - no empty segment ("//", "/a//b"), except the trailing slash described above;
///   - at most kMaxPathSegments segments and kMaxQueryParams query parameters; no empty
///     parameter ("a=1&&b=2"), no empty key ("=v"), no duplicate key (after decoding).
Result<Target> ParseTarget(std::string_view target);

/// A tile route's coordinates and file extension.
struct TileRequest {
  TileId tile;
  std::string extension;  ///< without the dot: "png"
};

/// Parses the last three segments of "/tiles/{layer}/{z}/{x}/{y}.{ext}" (already
/// percent-decoded by ParseTarget).
///
/// z, x and y are canonical decimal numbers: ASCII digits only, no sign, no '+', no
/// spaces, and no leading zero except "0" itself (so that one tile has one URL and one
/// cache entry). `y_with_ext` is split at its first '.'.
/// @param extensions the extensions the route serves, without dots ({"png", "tif"}).
/// @return kInvalidArgument for a malformed number, a missing y or a tile outside the
///   tile matrix (z > kMaxZoom, x or y >= 2^z, numbers too long to fit); kNotFound for an
///   extension not in `extensions` (or none).
Result<TileRequest> ParseTilePath(std::string_view z, std::string_view x,
                                  std::string_view y_with_ext,
                                  std::span<const std::string_view> extensions);

/// The layers of the tile routes.
enum class TileLayer { kDem, kMesh, kDiff };

/// A tile route's request, as the handler serves it (DESIGN.md section 8):
///   /tiles/dem/{z}/{x}/{y}.{png|tif|f32}?v=N|latest&encoding=terrarium|mapbox
///   /tiles/mesh/{z}/{x}/{y}.glb?v=N|latest
///   /tiles/diff/{z}/{x}/{y}.{png|f32}?from=A&to=B
struct TileRoute {
  TileLayer layer = TileLayer::kDem;
  TileRequest request;
  std::optional<int64_t> version;  ///< dem, mesh: v=N (pinned); nullopt: v=latest or no v
  bool mapbox = false;             ///< dem: encoding=mapbox (terrarium by default)
  int64_t from = 0, to = 0;        ///< diff: both required
};

/// Parses the tile route of a parsed target ("tiles", layer, z, x, y.ext), in this order:
/// the coordinates (ParseTilePath), then the layer's query parameters; others are ignored.
/// v, from and to are decimal integers (std::from_chars: an optional '-', no '+'); which
/// versions exist is the tile service's business (404).
/// @return kNotFound if the target is no tile route or its extension is not the layer's;
///   kInvalidArgument for a bad coordinate, v, encoding, from or to, the message naming
///   the field (never echoing its bytes).
Result<TileRoute> ParseTileRoute(const Target& target);

}  // namespace strata::server
