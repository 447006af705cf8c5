// Fuzz the WebSocket client messages of WS /ws: any text must parse to a valid
// subscription or ping, or give an Error; an accepted subscription must satisfy its
// documented ranges, and the messages built from it must be valid JSON.
#include <array>
#include <cstddef>
#include <cstdint>
#include <cstring>
#include <map>
#include <nlohmann/json.hpp>
#include <string_view>
#include <vector>

#include "strata/core/ws_messages.h"

namespace {

using namespace strata;

constexpr std::array<std::string_view, 3> kLayers = {"dem", "mesh", "diff"};

void Check(bool ok) {
  if (!ok) __builtin_trap();
}

void CheckJson(const std::string& text) {
  Check(!nlohmann::json::parse(text, nullptr, false).is_discarded());
}

}  // namespace

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  const std::string_view text(reinterpret_cast<const char*>(data), size);
  auto message = ParseClientMessage(text, kLayers);
  if (!message.ok()) {
    Check(message.error().code == strata::ErrorCode::kInvalidArgument);
    CheckJson(ErrorMessage(message.error().message));
    return 0;
  }
  Check(size <= kMaxWsMessageBytes);
  if (message->type != ClientMessageType::kSubscribe) return 0;
  const Subscription& s = message->subscription;
  Check(0 <= s.min_zoom && s.min_zoom <= s.max_zoom && s.max_zoom <= strata::kMaxZoom);
  Check(s.west_deg >= -180 && s.west_deg <= 180 && s.east_deg >= -180 && s.east_deg <= 180);
  Check(s.south_deg >= -kMaxMercatorLat_deg && s.south_deg <= s.north_deg &&
        s.north_deg <= kMaxMercatorLat_deg);
  for (const std::string& layer : s.layers) Check(s.WantsLayer(layer));

  // Tiles from the input bytes, including invalid ones, and the version message.
  std::map<std::string, std::vector<TileId>> changed;
  for (std::size_t i = 0; i + 12 <= size && i < 12 * 16; i += 12) {
    TileId t;
    std::memcpy(&t.z, data + i, 4);
    std::memcpy(&t.x, data + i + 4, 4);
    std::memcpy(&t.y, data + i + 8, 4);
    const bool wanted = s.Wants("dem", t);
    if (wanted) Check(strata::IsValidTile(t) && t.z >= s.min_zoom && t.z <= s.max_zoom);
    changed["dem"].push_back(t);
  }
  const TileId world{0, 0, 0};
  Check(s.Wants("dem", world) == (s.min_zoom == 0 && s.WantsLayer("dem")));
  changed["mesh"].push_back(world);
  CheckJson(VersionMessage(1, changed, &s));
  return 0;
}
