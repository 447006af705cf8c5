#include "strata/server/request_target.h"

#include <algorithm>
#include <array>
#include <charconv>
#include <cstdint>

namespace strata::server {
namespace {

Error Malformed(std::string message) {
  return MakeError(ErrorCode::kInvalidArgument, "request target: " + std::move(message));
}

// RFC 3986 section 2.3 unreserved and section 2.2 sub-delims, plus ':' and '@' (pchar,
// section 3.3). '%' starts an escape and is checked separately.
bool IsPchar(char c) {
  if ((c >= 'a' && c <= 'z') || (c >= 'A' && c <= 'Z') || (c >= '0' && c <= '9')) return true;
  switch (c) {  // unreserved - . _ ~, sub-delims ! $ & ' ( ) * + , ; =, then : @
    case '-':
    case '.':
    case '_':
    case '~':
    case '!':
    case '$':
    case '&':
    case '\'':
    case '(':
    case ')':
    case '*':
    case '+':
    case ',':
    case ';':
    case '=':
    case ':':
    case '@':
      return true;
    default:
      return false;
  }
}

int HexValue(char c) {
  if (c >= '0' && c <= '9') return c - '0';
  if (c >= 'a' && c <= 'f') return c - 'a' + 10;
  if (c >= 'A' && c <= 'F') return c - 'A' + 10;
  return -1;
}

enum class Part { kSegment, kQuery };

// Percent-decodes one path segment or one query key/value. `offset` is the position of
// `in` inside the whole target, for messages.
Result<std::string> Decode(std::string_view in, Part part, std::size_t offset) {
  std::string out;
  out.reserve(in.size());
  for (std::size_t i = 0; i < in.size(); ++i) {
    const char c = in[i];
    const std::size_t at = offset + i;
    char decoded = c;
    if (c == '%') {
      const int hi = i + 1 < in.size() ? HexValue(in[i + 1]) : -1;
      const int lo = i + 2 < in.size() ? HexValue(in[i + 2]) : -1;
      if (hi < 0 || lo < 0) {
        return Malformed("invalid percent-escape at byte " + std::to_string(at));
      }
      decoded = static_cast<char>(hi * 16 + lo);
      i += 2;
      const auto byte = static_cast<unsigned char>(decoded);
      if (byte < 0x20 || byte > 0x7e) {
        return Malformed("escape at byte " + std::to_string(at) +
                         " decodes to a control or non-ASCII byte");
      }
      if (part == Part::kSegment && (decoded == '/' || decoded == '\\')) {
        return Malformed("escape at byte " + std::to_string(at) +
                         " decodes to a path separator inside a segment");
      }
    } else if (part == Part::kQuery && c == '+') {
      decoded = ' ';  // application/x-www-form-urlencoded (WHATWG URL, section 5.1)
    } else if (!IsPchar(c) && !(part == Part::kQuery && (c == '/' || c == '?'))) {
      return Malformed("byte " + std::to_string(at) + " is not allowed unencoded");
    }
    out.push_back(decoded);
  }
  return out;
}

Result<void> ParsePath(std::string_view path, Target& target) {
  // path starts with '/'; each segment runs up to the next '/'.
  std::size_t pos = 1;
  while (pos <= path.size()) {
    if (pos == path.size()) {
      target.trailing_slash = pos > 1;
      break;
    }
    const std::size_t end = std::min(path.find('/', pos), path.size());
    if (end == pos) return Malformed("empty path segment at byte " + std::to_string(pos));
    if (target.segments.size() == kMaxPathSegments) {
      return Malformed("more than " + std::to_string(kMaxPathSegments) + " path segments");
    }
    auto segment = Decode(path.substr(pos, end - pos), Part::kSegment, pos);
    if (!segment.ok()) return segment.error();
    // RFC 3986 section 3.3 dot-segments, compared after decoding so that %2e%2e counts.
    if (*segment == "." || *segment == "..") {
      return Malformed("dot segment at byte " + std::to_string(pos));
    }
    target.segments.push_back(std::move(*segment));
    pos = end + 1;
  }
  return {};
}

Result<void> ParseQuery(std::string_view query, std::size_t offset, Target& target) {
  if (query.empty()) return {};
  std::size_t pos = 0;
  while (true) {
    const std::size_t end = std::min(query.find('&', pos), query.size());
    const std::size_t at = offset + pos;
    const std::string_view param = query.substr(pos, end - pos);
    if (param.empty()) return Malformed("empty query parameter at byte " + std::to_string(at));
    if (target.query.size() == kMaxQueryParams) {
      return Malformed("more than " + std::to_string(kMaxQueryParams) + " query parameters");
    }
    const std::size_t eq = std::min(param.find('='), param.size());
    auto key = Decode(param.substr(0, eq), Part::kQuery, at);
    if (!key.ok()) return key.error();
    if (key->empty()) return Malformed("empty query key at byte " + std::to_string(at));
    auto value = eq < param.size() ? Decode(param.substr(eq + 1), Part::kQuery, at + eq + 1)
                                   : Result<std::string>(std::string());
    if (!value.ok()) return value.error();
    if (!target.query.emplace(std::move(*key), std::move(*value)).second) {
      return Malformed("duplicate query key at byte " + std::to_string(at));
    }
    if (end == query.size()) break;
    pos = end + 1;
  }
  return {};
}

// A canonical decimal number: digits, no sign, no leading zero but "0". Numbers longer
// than any tile coordinate can be (2^30 has 10 digits) become INT64_MAX, so that the
// range check reports them (400) only after all three are known to be well-formed.
Result<int64_t> ParseCoordinate(std::string_view s, const char* what) {
  if (s.empty()) return Malformed(std::string(what) + " is empty");
  if (!std::all_of(s.begin(), s.end(), [](char c) { return c >= '0' && c <= '9'; })) {
    return Malformed(std::string(what) + " is not a decimal number");
  }
  if (s.size() > 1 && s[0] == '0') return Malformed(std::string(what) + " has a leading zero");
  if (s.size() > 10) return INT64_MAX;
  int64_t v = 0;
  for (char c : s) v = v * 10 + (c - '0');  // at most 9'999'999'999: no overflow
  return v;
}

// A decimal query parameter (std::from_chars), nullopt if absent.
Result<std::optional<int64_t>> QueryInt(const Target& t, const char* key) {
  auto v = t.Get(key);
  if (!v) return std::optional<int64_t>();
  int64_t n = 0;
  const auto [p, ec] = std::from_chars(v->data(), v->data() + v->size(), n);
  if (ec != std::errc() || p != v->data() + v->size()) {
    return MakeError(ErrorCode::kInvalidArgument,
                     std::string("query parameter '") + key + "' is not an integer");
  }
  return std::optional<int64_t>(n);
}

}  // namespace

std::optional<std::string> Target::Get(std::string_view key) const {
  const auto it = query.find(key);
  if (it == query.end()) return std::nullopt;
  return it->second;
}

Result<Target> ParseTarget(std::string_view target) {
  if (target.empty() || target[0] != '/') return Malformed("does not start with '/'");
  if (target.size() > kMaxTargetBytes) {
    return Malformed("longer than " + std::to_string(kMaxTargetBytes) + " bytes");
  }
  if (target.find('#') != std::string_view::npos) return Malformed("contains a fragment");
  const std::size_t q = std::min(target.find('?'), target.size());
  Target out;
  if (auto path = ParsePath(target.substr(0, q), out); !path.ok()) return path.error();
  if (q < target.size()) {
    if (auto query = ParseQuery(target.substr(q + 1), q + 1, out); !query.ok()) {
      return query.error();
    }
  }
  return out;
}

Result<TileRequest> ParseTilePath(std::string_view z, std::string_view x,
                                  std::string_view y_with_ext,
                                  std::span<const std::string_view> extensions) {
  const std::size_t dot = std::min(y_with_ext.find('.'), y_with_ext.size());
  auto zv = ParseCoordinate(z, "tile z");
  if (!zv.ok()) return zv.error();
  auto xv = ParseCoordinate(x, "tile x");
  if (!xv.ok()) return xv.error();
  auto yv = ParseCoordinate(y_with_ext.substr(0, dot), "tile y");
  if (!yv.ok()) return yv.error();
  if (*zv > kMaxZoom) {
    return MakeError(ErrorCode::kInvalidArgument,
                     "tile z is above the largest zoom " + std::to_string(kMaxZoom));
  }
  const int64_t n = int64_t{1} << *zv;
  if (*xv >= n || *yv >= n) {
    return MakeError(ErrorCode::kInvalidArgument, std::string("tile ") + (*xv >= n ? "x" : "y") +
                                                      " is outside the tile matrix (< 2^z)");
  }
  TileRequest out{{static_cast<int>(*zv), static_cast<int>(*xv), static_cast<int>(*yv)}, {}};
  const std::string_view ext = dot < y_with_ext.size() ? y_with_ext.substr(dot + 1) : "";
  if (std::find(extensions.begin(), extensions.end(), ext) == extensions.end()) {
    return MakeError(ErrorCode::kNotFound, "tile extension not served by this route");
  }
  out.extension = std::string(ext);
  return out;
}

Result<TileRoute> ParseTileRoute(const Target& target) {
  static constexpr std::array<std::string_view, 3> kDem = {"png", "tif", "f32"};
  static constexpr std::array<std::string_view, 1> kMesh = {"glb"};
  static constexpr std::array<std::string_view, 2> kDiff = {"png", "f32"};
  const auto& s = target.segments;
  if (s.size() != 5 || s[0] != "tiles" || (s[1] != "dem" && s[1] != "mesh" && s[1] != "diff")) {
    return MakeError(ErrorCode::kNotFound, "not a tile route");
  }
  TileRoute out;
  out.layer = s[1] == "dem"    ? TileLayer::kDem
              : s[1] == "mesh" ? TileLayer::kMesh
                               : TileLayer::kDiff;
  std::span<const std::string_view> exts = kDiff;
  if (out.layer == TileLayer::kDem) exts = kDem;
  if (out.layer == TileLayer::kMesh) exts = kMesh;
  auto tile = ParseTilePath(s[2], s[3], s[4], exts);
  if (!tile.ok()) return tile.error();
  out.request = std::move(*tile);
  if (out.layer == TileLayer::kDiff) {
    auto from = QueryInt(target, "from");
    auto to = QueryInt(target, "to");
    if (!from.ok() || !to.ok() || !*from || !*to) {
      return MakeError(ErrorCode::kInvalidArgument, "from and to (version ids) are required");
    }
    out.from = **from;
    out.to = **to;
    return out;
  }
  if (out.layer == TileLayer::kDem) {
    const std::string enc = target.Get("encoding").value_or("terrarium");
    if (enc != "terrarium" && enc != "mapbox") {
      return MakeError(ErrorCode::kInvalidArgument, "encoding must be terrarium or mapbox");
    }
    out.mapbox = enc == "mapbox";
  }
  if (auto v = target.Get("v"); v && *v != "latest") {
    auto n = QueryInt(target, "v");
    if (!n.ok()) return n.error();
    out.version = **n;
  }
  return out;
}

}  // namespace strata::server
