#include "strata/core/ws_messages.h"

#include <algorithm>
#include <cmath>
#include <nlohmann/json.hpp>

namespace strata {
namespace {

using nlohmann::json;
using nlohmann::ordered_json;  // keeps "type" first, as DESIGN.md shows the messages

// Slack for tile edges computed in floating point (tile 0 starts at -180 +- 1 ulp).
constexpr double kEdgeEps_deg = 1e-9;

Error Bad(std::string message) {
  return MakeError(ErrorCode::kInvalidArgument, std::move(message));
}

// Client strings are never echoed, but pose vehicle names may hold any bytes: replace
// invalid UTF-8 instead of throwing.
std::string Dump(const ordered_json& j) {
  return j.dump(-1, ' ', false, ordered_json::error_handler_t::replace);
}

Result<std::vector<std::string>> ParseLayers(const json& j,
                                             std::span<const std::string_view> known) {
  if (!j.is_array() || j.empty()) {
    return Bad("subscribe: \"layers\" must be a non-empty array of layer names (omit it for all)");
  }
  std::vector<std::string> layers;
  for (const json& layer : j) {
    if (!layer.is_string()) return Bad("subscribe: \"layers\" must hold strings");
    const auto& name = layer.get_ref<const std::string&>();
    if (std::find(known.begin(), known.end(), name) == known.end()) {
      std::string list;
      for (std::string_view k : known) list += (list.empty() ? "" : ", ") + std::string(k);
      return Bad("subscribe: unknown layer (known: " + list + ")");
    }
    layers.push_back(name);
  }
  std::sort(layers.begin(), layers.end());
  if (std::adjacent_find(layers.begin(), layers.end()) != layers.end()) {
    return Bad("subscribe: a layer is listed twice");
  }
  return layers;
}

Result<void> ParseBbox(const json& j, Subscription& s) {
  if (!j.is_array() || j.size() != 4 ||
      !std::all_of(j.begin(), j.end(), [](const json& v) { return v.is_number(); })) {
    return Bad("subscribe: \"bbox\" must be [west, south, east, north] in degrees");
  }
  const double w = j[0].get<double>(), so = j[1].get<double>();
  const double e = j[2].get<double>(), n = j[3].get<double>();
  const auto in = [](double v, double lim) { return std::isfinite(v) && v >= -lim && v <= lim; };
  if (!in(w, 180) || !in(e, 180)) return Bad("subscribe: bbox longitudes must be in [-180, 180]");
  if (!in(so, 90) || !in(n, 90)) return Bad("subscribe: bbox latitudes must be in [-90, 90]");
  if (so > n) return Bad("subscribe: bbox south must not be above north");
  s.west_deg = w;
  s.east_deg = e;  // west > east: crosses the antimeridian (RFC 7946 section 5.2)
  s.south_deg = std::clamp(so, -kMaxMercatorLat_deg, kMaxMercatorLat_deg);
  s.north_deg = std::clamp(n, -kMaxMercatorLat_deg, kMaxMercatorLat_deg);
  return {};
}

Result<void> ParseZooms(const json& j, Subscription& s) {
  // nlohmann stores non-negative integers as unsigned; negatives and 1.5 fail here.
  if (!j.is_array() || j.size() != 2 || !j[0].is_number_unsigned() || !j[1].is_number_unsigned() ||
      j[0].get<uint64_t>() > j[1].get<uint64_t>() ||
      j[1].get<uint64_t>() > static_cast<uint64_t>(kMaxZoom)) {
    return Bad("subscribe: \"zooms\" must be [z0, z1], integers with 0 <= z0 <= z1 <= " +
               std::to_string(kMaxZoom));
  }
  s.min_zoom = static_cast<int>(j[0].get<uint64_t>());
  s.max_zoom = static_cast<int>(j[1].get<uint64_t>());
  return {};
}

}  // namespace

bool Subscription::WantsLayer(std::string_view layer) const {
  return layers.empty() || std::binary_search(layers.begin(), layers.end(), layer);
}

bool Subscription::Wants(std::string_view layer, const TileId& tile) const {
  if (!IsValidTile(tile) || tile.z < min_zoom || tile.z > max_zoom) return false;
  if (!WantsLayer(layer)) return false;
  // Tile bounds in degrees (mapping/tiles.h), then closed-rectangle intersection.
  const MercatorRect r = TileBounds(tile);
  double lon0, lat0, lon1, lat1;
  MercatorToLonLat(r.x0, r.y0, lon0, lat0);
  MercatorToLonLat(r.x1, r.y1, lon1, lat1);
  if (lat0 > north_deg + kEdgeEps_deg || lat1 < south_deg - kEdgeEps_deg) return false;
  const auto overlaps = [&](double w, double e) {
    return lon0 <= e + kEdgeEps_deg && lon1 >= w - kEdgeEps_deg;
  };
  if (west_deg <= east_deg) return overlaps(west_deg, east_deg);
  return overlaps(west_deg, 180) || overlaps(-180, east_deg);  // across the antimeridian
}

Result<ClientMessage> ParseClientMessage(std::string_view text,
                                         std::span<const std::string_view> known_layers) {
  if (text.size() > kMaxWsMessageBytes) {
    return Bad("message larger than " + std::to_string(kMaxWsMessageBytes) + " bytes");
  }
  const json j = json::parse(text, nullptr, /*allow_exceptions=*/false);
  if (j.is_discarded()) return Bad("message is not JSON");
  if (!j.is_object()) return Bad("message must be a JSON object");
  const auto type = j.find("type");
  if (type == j.end() || !type->is_string()) return Bad("message needs a string \"type\"");
  ClientMessage out;
  if (*type == "ping") {
    if (j.size() != 1) return Bad("ping: unknown field (only \"type\")");
    out.type = ClientMessageType::kPing;
    return out;
  }
  if (*type != "subscribe") return Bad("unknown message type (subscribe, ping)");
  out.type = ClientMessageType::kSubscribe;
  for (const auto& [key, value] : j.items()) {
    Result<void> field;
    if (key == "type") continue;
    if (key == "layers") {
      auto layers = ParseLayers(value, known_layers);
      if (!layers.ok()) return layers.error();
      out.subscription.layers = std::move(*layers);
    } else if (key == "bbox") {
      field = ParseBbox(value, out.subscription);
    } else if (key == "zooms") {
      field = ParseZooms(value, out.subscription);
    } else {
      return Bad("subscribe: unknown field (type, layers, bbox, zooms)");
    }
    if (!field.ok()) return field.error();
  }
  return out;
}

std::string VersionMessage(int64_t id, const std::map<std::string, std::vector<TileId>>& changed,
                           const Subscription* filter) {
  ordered_json layers = ordered_json::object();
  for (const auto& [layer, tiles] : changed) {
    if (filter && !filter->WantsLayer(layer)) continue;
    ordered_json list = ordered_json::array();
    for (const TileId& t : tiles) {
      if (!filter || filter->Wants(layer, t)) list.push_back({t.z, t.x, t.y});
    }
    if (!list.empty()) layers[layer] = std::move(list);
  }
  ordered_json j = {{"type", "version"}, {"id", id}, {"changed", std::move(layers)}};
  return Dump(j);
}

std::string ResyncMessage(int64_t version) {
  return Dump(ordered_json{{"type", "resync"}, {"version", version}});
}

std::string PoseMessage(const PoseUpdate& p) {
  ordered_json j = {{"type", "pose"},   {"vehicle", p.vehicle}, {"t", p.t_s},
                    {"lon", p.lon_deg}, {"lat", p.lat_deg},     {"h", p.h_m},
                    {"enu", p.enu_m},   {"q", p.q_xyzw}};
  return Dump(j);  // nlohmann writes NaN and infinities as null
}

std::string PongMessage() { return R"({"type":"pong"})"; }

std::string ErrorMessage(std::string_view message) {
  return Dump(ordered_json{{"type", "error"}, {"message", std::string(message)}});
}

}  // namespace strata
