/// @file options_valid.cpp
/// @brief IsValid of strata::client's options (ClientOptions, FetchOptions,
/// WatchOptions), in the style of TsdfOptions's: one rule a line, each written positively
/// inside !( ) so that a NaN fails it.
#include <algorithm>
#include <charconv>
#include <chrono>
#include <cmath>
#include <string>

#include "strata/client/client.h"
#include "strata/client/fetch.h"
#include "strata/client/watch.h"
#include "strata/core/tiles.h"

namespace strata::client {
namespace {

/// A timer's duration: now() + d must not overflow.
constexpr std::chrono::milliseconds kMaxDuration = std::chrono::hours(24);

}  // namespace

bool ClientOptions::IsValid(std::string* why) const {
  auto fail = [&](const char* m) {
    if (why) *why = m;
    return false;
  };
  // The token goes into a header (and a WebSocket subprotocol): no spaces, no control
  // characters, nothing that could end the header.
  if (!std::all_of(token.begin(), token.end(), [](char c) { return c > ' ' && c < 0x7f; }))
    return fail("token must be printable ASCII without spaces");
  // As `strata fetch|watch --timeout` (positive).
  if (!(timeout > std::chrono::milliseconds(0) && timeout <= kMaxDuration))
    return fail("timeout must be in (0, 24 h]");
  if (!(max_body_bytes >= 1)) return fail("max_body_bytes must be >= 1");
  return true;
}

bool FetchOptions::IsValid(std::string* why) const {
  auto fail = [&](const char* m) {
    if (why) *why = m;
    return false;
  };
  if (!(layer == "dem" || layer == "mesh")) return fail("layer must be dem or mesh");
  if (layer == "dem") {
    if (!(format.empty() || format == "png" || format == "tif" || format == "f32"))
      return fail("format must be png, tif or f32 for dem");
    if (!(encoding == "terrarium" || encoding == "mapbox"))
      return fail("encoding must be terrarium or mapbox");
  } else if (!(format.empty() || format == "glb")) {
    return fail("format must be glb for mesh");
  }
  if (bbox) {
    const auto& b = *bbox;
    if (!(std::all_of(b.begin(), b.end(), [](double d) { return std::isfinite(d); }) &&
          b[0] >= -180 && b[2] <= 180 && b[0] < b[2] && b[1] >= -90 && b[3] <= 90 && b[1] < b[3]))
      return fail("bbox must be west, south, east, north with west < east, south < north");
  }
  if (min_zoom && !(*min_zoom >= 0 && *min_zoom <= kMaxZoom))
    return fail("min_zoom must be in [0, 30]");
  if (max_zoom && !(*max_zoom >= 0 && *max_zoom <= kMaxZoom))
    return fail("max_zoom must be in [0, 30]");
  if (min_zoom && max_zoom && !(*min_zoom <= *max_zoom))
    return fail("min_zoom must not be above max_zoom");
  if (version != "latest") {
    int64_t v = 0;
    const auto [end, ec] = std::from_chars(version.data(), version.data() + version.size(), v);
    if (!(ec == std::errc() && end == version.data() + version.size() && v >= 1))
      return fail("version must be latest or a version id");
  }
  if (out_dir.empty()) return fail("out_dir must not be empty");
  if (!(max_tiles >= 1)) return fail("max_tiles must be >= 1");
  return true;
}

bool WatchOptions::IsValid(std::string* why) const {
  auto fail = [&](const char* m) {
    if (why) *why = m;
    return false;
  };
  using std::chrono::milliseconds;
  // What the server's subscribe accepts (core/ws_messages.h); which layers exist is its
  // to say.
  if (std::any_of(layers.begin(), layers.end(), [](const std::string& l) { return l.empty(); }))
    return fail("layers must not hold an empty name");
  {
    std::vector<std::string> sorted = layers;
    std::sort(sorted.begin(), sorted.end());
    if (std::adjacent_find(sorted.begin(), sorted.end()) != sorted.end())
      return fail("layers must not list a layer twice");
  }
  if (bbox) {
    const auto& b = *bbox;
    const auto in = [](double v, double lim) { return std::isfinite(v) && v >= -lim && v <= lim; };
    // West may be east of east: a box across the antimeridian.
    if (!(in(b[0], 180) && in(b[2], 180) && in(b[1], 90) && in(b[3], 90) && b[1] <= b[3]))
      return fail("bbox must be west, south, east, north in degrees with south <= north");
  }
  if (zooms && !((*zooms)[0] >= 0 && (*zooms)[0] <= (*zooms)[1] && (*zooms)[1] <= kMaxZoom))
    return fail("zooms must be [z0, z1] with 0 <= z0 <= z1 <= 30");
  if (since && !(*since >= 0)) return fail("since must be >= 0");
  if (!(backoff_min > milliseconds(0) && backoff_min <= kMaxDuration))
    return fail("backoff_min must be in (0, 24 h]");
  if (!(backoff_max >= backoff_min && backoff_max <= kMaxDuration))
    return fail("backoff_max must be in [backoff_min, 24 h]");
  if (!(idle_timeout > milliseconds(0) && idle_timeout <= kMaxDuration))
    return fail("idle_timeout must be in (0, 24 h]");
  return true;
}

}  // namespace strata::client
