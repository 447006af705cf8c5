// Fuzz the HTTP request parsing of the server: the request-target (path, query), the tile
// coordinates of a tile route, and the auth headers (Authorization, Sec-WebSocket-Protocol).
// Any bytes must give a value or an Error, never a crash; accepted values must satisfy the
// rules the parsers promise (checked here, __builtin_trap on a violation).
#include <array>
#include <cstddef>
#include <cstdint>
#include <string>
#include <string_view>

#include "strata/core/tiles.h"
#include "strata/server/auth.h"
#include "strata/server/request_target.h"

namespace {

using namespace strata;
using namespace strata::server;

constexpr std::array<std::string_view, 3> kExtensions = {"png", "tif", "f32"};

void Check(bool ok) {
  if (!ok) __builtin_trap();
}

void CheckTile(std::string_view z, std::string_view x, std::string_view y_ext) {
  auto t = ParseTilePath(z, x, y_ext, kExtensions);
  if (!t.ok()) {
    const auto code = t.error().code;
    Check(code == strata::ErrorCode::kInvalidArgument || code == strata::ErrorCode::kNotFound);
    return;
  }
  Check(strata::IsValidTile(t->tile));
  // Canonical: one tile, one spelling.
  Check(std::to_string(t->tile.z) == z && std::to_string(t->tile.x) == x);
  Check(std::to_string(t->tile.y) + "." + t->extension == y_ext);
}

void CheckTarget(std::string_view input) {
  auto t = ParseTarget(input);
  if (!t.ok()) {
    Check(t.error().code == strata::ErrorCode::kInvalidArgument);
    return;
  }
  Check(input.size() <= kMaxTargetBytes && input[0] == '/');
  Check(t->segments.size() <= kMaxPathSegments && t->query.size() <= kMaxQueryParams);
  for (const std::string& s : t->segments) {
    Check(!s.empty() && s != "." && s != "..");
    for (char c : s) Check(c != '/' && c != '\\' && c >= 0x20 && c <= 0x7e);
  }
  for (const auto& [key, value] : t->query) {
    Check(!key.empty());
    for (char c : key + value) Check(c >= 0x20 && c <= 0x7e);
    Check(t->Get(key) == value);
  }
  const auto& s = t->segments;
  if (s.size() >= 3) CheckTile(s[s.size() - 3], s[s.size() - 2], s[s.size() - 1]);
}

}  // namespace

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  const std::string_view input(reinterpret_cast<const char*>(data), size);
  CheckTarget(input);

  // The tile parser on the input split at its first two '/' (z/x/y.ext).
  const std::size_t a = input.find('/');
  const std::size_t b = a == std::string_view::npos ? a : input.find('/', a + 1);
  if (b != std::string_view::npos) {
    CheckTile(input.substr(0, a), input.substr(a + 1, b - a - 1), input.substr(b + 1));
  }
  if (auto id = strata::ParseTileId(std::string(input))) {
    Check(strata::IsValidTile(*id));
  }

  // Header values.
  if (auto token = BearerToken(input)) {
    Check(!token->empty() && token->size() <= input.size());
    for (char c : *token) Check(c > 0x20 && c < 0x7f);
  }
  if (auto ws = ParseWsProtocols(input); ws.ok() && ws->token) {
    Check(!ws->token->empty());
    for (char c : *ws->token) Check(c > 0x20 && c < 0x7f && c != ',');
  }
  return 0;
}
