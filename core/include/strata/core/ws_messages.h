/// @file subscription.h
/// @brief The JSON text messages of `WS /ws` (DESIGN.md section 8): client subscribe and
/// ping messages in, version / resync / pose / pong / error messages out.
///
/// Client to server (one JSON object per text frame, at most kMaxWsMessageBytes):
/// @code
/// {"type":"subscribe","layers":["dem","mesh"],"bbox":[w,s,e,n],"zooms":[z0,z1]}
/// {"type":"ping"}
/// @endcode
/// Every field of subscribe but "type" is optional: all layers, the whole world, all
/// zooms. A new subscribe replaces the previous one. Unknown fields are errors (a typo
/// such as "zoom" must not silently subscribe to every zoom).
///
/// Server to client: {"type":"version","id":N,"changed":{"dem":[[z,x,y],...]}},
/// {"type":"resync","version":N}, {"type":"pose",...}, {"type":"pong"},
/// {"type":"error","message":"..."}.
#pragma once

#include <array>
#include <cstddef>
#include <cstdint>
#include <map>
#include <span>
#include <string>
#include <string_view>
#include <vector>

#include "strata/core/tiles.h"
#include "strata/result.h"

namespace strata {

/// Largest client text message accepted, bytes.
inline constexpr std::size_t kMaxWsMessageBytes = 4096;
/// Latitude limit of WebMercatorQuad, degrees.
inline constexpr double kMaxMercatorLat_deg = 85.0511287798066;

/// What a client wants to hear about. Default: every layer, the whole world, all zooms.
/// A plain value: const members may be called from any thread.
struct Subscription {
  /// Layers, sorted; empty means every layer.
  std::vector<std::string> layers;
  /// Bounding box, WGS84 degrees (RFC 7946 section 5 order). west > east crosses the
  /// antimeridian. Latitudes are clamped to +-kMaxMercatorLat_deg.
  double west_deg = -180, south_deg = -kMaxMercatorLat_deg;
  double east_deg = 180, north_deg = kMaxMercatorLat_deg;
  /// Zoom range, inclusive.
  int min_zoom = 0, max_zoom = kMaxZoom;

  /// Whether `layer` is subscribed.
  bool WantsLayer(std::string_view layer) const;
  /// Whether a change of `tile` in `layer` is wanted: the layer is subscribed, z is in
  /// [min_zoom, max_zoom] and the tile's bounds intersect the bbox (closed rectangles,
  /// so a tile that only touches the bbox edge counts). False for an invalid tile.
  bool Wants(std::string_view layer, const TileId& tile) const;
};

/// The kinds of client message.
enum class ClientMessageType { kSubscribe, kPing };

/// A parsed client message; `subscription` is set for kSubscribe.
struct ClientMessage {
  ClientMessageType type = ClientMessageType::kPing;
  Subscription subscription;
};

/// Parses one client text message.
/// @param known_layers the layers the server serves ("dem", "mesh", "diff").
/// Errors (kInvalidArgument, a message fit to send back in ErrorMessage): too large, not
/// JSON, not an object, unknown "type" or field; layers not a non-empty array of
/// distinct known layer names; bbox not 4 finite numbers with -180 <= lon <= 180,
/// -90 <= lat <= 90 and south <= north; zooms not 2 integers with
/// 0 <= z0 <= z1 <= kMaxZoom.
Result<ClientMessage> ParseClientMessage(std::string_view text,
                                         std::span<const std::string_view> known_layers);

/// {"type":"version","id":N,"changed":{layer:[[z,x,y],...]}}. With a `filter`, only the
/// layers and tiles it Wants (a layer left with no tiles is omitted); without, all.
/// The message is produced even when nothing is left, so every client learns every
/// version id. Layers in map order; tiles in the given order.
std::string VersionMessage(int64_t id, const std::map<std::string, std::vector<TileId>>& changed,
                           const Subscription* filter);
/// {"type":"resync","version":N}: the client missed messages and should re-fetch.
std::string ResyncMessage(int64_t version);

/// A live vehicle pose.
struct PoseUpdate {
  std::string vehicle;
  double t_s = 0;                   ///< data time, UTC seconds (DESIGN.md section 2)
  double lon_deg = 0, lat_deg = 0;  ///< WGS84 degrees
  double h_m = 0;  ///< height, metres, in the same vertical reference as the site origin
  std::array<double, 3> enu_m{};  ///< body origin in the site's map ENU frame, metres
  /// Rotation of T_map_body: body (FRD) vectors into map ENU, as in .tum files.
  std::array<double, 4> q_xyzw{0, 0, 0, 1};
};
/// {"type":"pose","vehicle":..,"t":..,"lon":..,"lat":..,"h":..,"enu":[x,y,z],
/// "q":[x,y,z,w]}. Non-finite numbers become null.
std::string PoseMessage(const PoseUpdate& pose);
/// {"type":"pong"}, the answer to a ping.
std::string PongMessage();
/// {"type":"error","message":...} for a client message that was refused.
std::string ErrorMessage(std::string_view message);

}  // namespace strata
