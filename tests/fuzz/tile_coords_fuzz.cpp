// Fuzz the tile coordinate parsers: strata::ParseTileId ("z/x/y") against a
// reference written from its contract, and the server's tile routes
// (/tiles/{layer}/{z}/{x}/{y}.{ext} with v=, encoding=, from=, to=) through ParseTarget and
// ParseTileRoute, the functions the request handler calls.
//
// Input: the raw bytes are given to ParseTileId and, if they start with '/', to the route
// parser as a whole target. Otherwise the first byte picks a layer (byte % 4: dem, mesh,
// diff, an unknown one) and the rest follows "/tiles/<layer>/", so that the fuzzer spends
// its time on coordinates and queries. Any violation of a promised rule traps.
#include <array>
#include <charconv>
#include <cstddef>
#include <cstdint>
#include <optional>
#include <string>
#include <string_view>

#include "strata/core/tiles.h"
#include "strata/server/request_target.h"

namespace {

using strata::ErrorCode;
using namespace strata;
using namespace strata::server;

void Check(bool ok) {
  if (!ok) __builtin_trap();
}

/// ParseTileId's contract: three fields of ASCII digits (leading zeros allowed, no sign)
/// separated by '/', nothing else, and a tile inside the tile matrix.
std::optional<TileId> ReferenceTileId(std::string_view s) {
  int64_t v[3] = {0, 0, 0};
  std::size_t pos = 0;
  for (int i = 0; i < 3; ++i) {
    const std::size_t start = pos;
    while (pos < s.size() && s[pos] >= '0' && s[pos] <= '9') {
      v[i] = std::min<int64_t>(v[i] * 10 + (s[pos] - '0'), int64_t{1} << 40);  // saturated
      ++pos;
    }
    if (pos == start) return std::nullopt;
    if (i < 2) {
      if (pos == s.size() || s[pos] != '/') return std::nullopt;
      ++pos;
    }
  }
  if (pos != s.size() || v[0] > strata::kMaxZoom) return std::nullopt;
  const int64_t n = int64_t{1} << v[0];
  if (v[1] >= n || v[2] >= n) return std::nullopt;
  return TileId{static_cast<int>(v[0]), static_cast<int>(v[1]), static_cast<int>(v[2])};
}

void CheckTileId(std::string_view s) {
  const auto got = strata::ParseTileId(std::string(s));
  const auto want = ReferenceTileId(s);
  Check(got.has_value() == want.has_value());
  if (!got) return;
  Check(*got == *want && strata::IsValidTile(*got));
  Check(strata::ParseTileId(got->ToString()) == got);  // round trip
}

bool Printable(std::string_view s) {
  for (char c : s)
    if (c < 0x20 || c > 0x7e) return false;
  return true;
}

std::optional<int64_t> FromChars(const std::string& s) {
  int64_t n = 0;
  const auto [p, ec] = std::from_chars(s.data(), s.data() + s.size(), n);
  if (ec != std::errc() || p != s.data() + s.size()) return std::nullopt;
  return n;
}

void CheckRoute(std::string_view input) {
  auto target = ParseTarget(input);
  if (!target.ok()) return;  // request_target_fuzz checks ParseTarget itself
  auto r = ParseTileRoute(*target);
  const auto& s = target->segments;
  const bool route =
      s.size() == 5 && s[0] == "tiles" && (s[1] == "dem" || s[1] == "mesh" || s[1] == "diff");
  if (!r.ok()) {
    const auto code = r.error().code;
    Check(code == ErrorCode::kInvalidArgument || code == ErrorCode::kNotFound);
    Check(route || code == ErrorCode::kNotFound);
    const std::string& m = r.error().message;
    Check(!m.empty() && m.size() <= 200 && Printable(m));
    return;
  }
  Check(route);
  const TileId& t = r->request.tile;
  Check(strata::IsValidTile(t));
  // Canonical: one tile, one spelling, and the same tile as ParseTileId's.
  const std::string& ext = r->request.extension;
  Check(std::to_string(t.z) == s[2] && std::to_string(t.x) == s[3]);
  Check(std::to_string(t.y) + "." + ext == s[4]);
  Check(strata::ParseTileId(s[2] + "/" + s[3] + "/" + std::to_string(t.y)) == t);
  const auto& q = *target;
  switch (r->layer) {
    case TileLayer::kDem: {
      Check(s[1] == "dem" && (ext == "png" || ext == "tif" || ext == "f32"));
      const std::string enc = q.Get("encoding").value_or("terrarium");
      Check(enc == (r->mapbox ? "mapbox" : "terrarium"));
      break;
    }
    case TileLayer::kMesh:
      Check(s[1] == "mesh" && ext == "glb" && !r->mapbox);
      break;
    case TileLayer::kDiff:
      Check(s[1] == "diff" && (ext == "png" || ext == "f32") && !r->version);
      Check(q.Get("from") && FromChars(*q.Get("from")) == r->from);
      Check(q.Get("to") && FromChars(*q.Get("to")) == r->to);
      return;
  }
  const auto v = q.Get("v");
  if (!v || *v == "latest") {
    Check(!r->version);
  } else {
    Check(r->version && FromChars(*v) == r->version);
  }
}

constexpr std::array<std::string_view, 4> kLayers = {"dem", "mesh", "diff", "dsm"};

}  // namespace

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  const std::string_view input(reinterpret_cast<const char*>(data), size);
  CheckTileId(input);
  if (input.empty()) return 0;
  if (input[0] == '/') {
    CheckRoute(input);
  } else {
    const std::string_view layer = kLayers[static_cast<uint8_t>(input[0]) % kLayers.size()];
    CheckRoute("/tiles/" + std::string(layer) + "/" + std::string(input.substr(1)));
  }
  return 0;
}
