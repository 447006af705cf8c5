// The pure handler: Answer (access, then the route's handler), the tile routes, the
// static files, and the head of an HTTP answer (SerializeHead, ReasonPhrase, the one
// Error-to-status mapping). Over 400 lines because ReasonPhrase's table must list, byte
// for byte as Beast spells them, every status the server sends; the JSON routes are in
// api_routes.cpp, the route table in route_table.cpp.
#include "strata/server/handler.h"

#include <zlib.h>

#include <algorithm>
#include <array>
#include <charconv>
#include <filesystem>
#include <fstream>
#include <functional>
#include <nlohmann/json.hpp>

#include "routes.h"
#include "strata/server/request_target.h"
#include "strata/server/route_table.h"

namespace strata::server {
namespace routes {
using nlohmann::json;

constexpr size_t kGzipMinBytes = 1024;
constexpr size_t kMaxStaticFileBytes = size_t{64} << 20;

std::shared_ptr<const std::string> Text(std::string s) {
  return std::make_shared<const std::string>(std::move(s));
}

HttpResponse Json(const json& j, const std::string& route, int status) {
  HttpResponse r;
  r.status = status;
  r.route = route;
  r.headers.emplace_back("Content-Type", "application/json");
  r.body = Text(j.dump());
  return r;
}

std::string Lower(std::string s) {
  for (char& c : s) c = static_cast<char>(std::tolower(static_cast<unsigned char>(c)));
  return s;
}

bool AcceptsGzip(const HttpRequest& req) {
  return Lower(req.Header("accept-encoding")).find("gzip") != std::string::npos;
}

/// RFC 1952 gzip of `in` (zlib's deflate with the gzip wrapper).
std::string Gzip(const std::string& in) {
  z_stream z{};
  deflateInit2(&z, 6, Z_DEFLATED, 15 + 16, 8, Z_DEFAULT_STRATEGY);
  std::string out(deflateBound(&z, in.size()) + 32, '\0');
  z.next_in = reinterpret_cast<Bytef*>(const_cast<char*>(in.data()));
  z.avail_in = static_cast<uInt>(in.size());
  z.next_out = reinterpret_cast<Bytef*>(out.data());
  z.avail_out = static_cast<uInt>(out.size());
  deflate(&z, Z_FINISH);
  out.resize(z.total_out);
  deflateEnd(&z);
  return out;
}

/// Whether If-None-Match names `etag` (a list, or "*"; W/ prefixes compared weakly).
bool Matches(const std::string& if_none_match, const std::string& etag) {
  if (if_none_match.empty()) return false;
  if (if_none_match == "*") return true;
  size_t pos = 0;
  while (pos < if_none_match.size()) {
    size_t end = if_none_match.find(',', pos);
    if (end == std::string::npos) end = if_none_match.size();
    std::string item = if_none_match.substr(pos, end - pos);
    const auto b = item.find_first_not_of(" \t"), e = item.find_last_not_of(" \t");
    item = b == std::string::npos ? "" : item.substr(b, e - b + 1);
    if (item.rfind("W/", 0) == 0) item = item.substr(2);
    if (item == etag) return true;
    pos = end + 1;
  }
  return false;
}

/// A decimal query parameter; nullopt if absent. kInvalidArgument if not a number.
Result<std::optional<int64_t>> Int(const Target& t, const char* key) {
  auto v = t.Get(key);
  if (!v) return std::optional<int64_t>();
  int64_t n = 0;
  const auto [p, ec] = std::from_chars(v->data(), v->data() + v->size(), n);
  if (ec != std::errc() || p != v->data() + v->size())
    return MakeError(ErrorCode::kInvalidArgument,
                     std::string("query parameter '") + key + "' is not an integer");
  return std::optional<int64_t>(n);
}

const char* ContentTypeOf(const std::string& ext) {
  static const std::map<std::string, const char*> kTypes = {{".html", "text/html; charset=utf-8"},
                                                            {".js", "text/javascript"},
                                                            {".mjs", "text/javascript"},
                                                            {".css", "text/css"},
                                                            {".json", "application/json"},
                                                            {".wasm", "application/wasm"},
                                                            {".png", "image/png"},
                                                            {".svg", "image/svg+xml"},
                                                            {".glb", "model/gltf-binary"},
                                                            {".ico", "image/x-icon"},
                                                            {".map", "application/json"},
                                                            {".txt", "text/plain; charset=utf-8"}};
  auto it = kTypes.find(ext);
  return it == kTypes.end() ? "application/octet-stream" : it->second;
}

/// A tile blob as a response: ETag, 304, caching, gzip where it pays.
HttpResponse TileResponse(const Call& c, const Result<std::optional<Blob>>& blob, bool pinned,
                          bool compressible, const std::string& route) {
  if (!blob) return ErrorResponse(blob.error(), route);
  HttpResponse r;
  r.route = route;
  const std::string cache = pinned ? "public, max-age=31536000, immutable"
                                   : "public, max-age=" + std::to_string(c.ctx.short_max_age_s);
  if (!*blob) {  // outside the site's bounds
    r.status = 204;
    r.headers.emplace_back("Cache-Control", cache);
    return r;
  }
  const Blob& b = **blob;
  const bool gzip = compressible && AcceptsGzip(c.req) && b.data->size() >= kGzipMinBytes;
  // A strong ETag names the bytes sent: the gzip variant has its own.
  const std::string etag = gzip ? b.etag.substr(0, b.etag.size() - 1) + "-gz\"" : b.etag;
  r.headers.emplace_back("ETag", etag);
  r.headers.emplace_back("Cache-Control", cache);
  if (compressible) r.headers.emplace_back("Vary", "Accept-Encoding");
  if (Matches(c.req.Header("if-none-match"), etag)) {
    r.status = 304;
    return r;
  }
  r.headers.emplace_back("Content-Type", b.media_type);
  if (gzip) {
    r.headers.emplace_back("Content-Encoding", "gzip");
    r.body = Text(Gzip(*b.data));
  } else {
    r.body = b.data;
  }
  return r;
}

HttpResponse Healthz(const Call& c) {
  return Json({{"status", "ok"}, {"latest_version", c.ctx.service->latest()}}, "/healthz");
}

HttpResponse MetricsText(const Call& c) {
  HttpResponse r;
  r.route = "/metrics";
  r.headers.emplace_back("Content-Type", std::string(kMetricsContentType));
  r.body = Text(c.ctx.metrics ? c.ctx.metrics->Text() : std::string());
  return r;
}

HttpResponse DemTileRoute(const Call& c) {
  const std::string route = "/tiles/dem/{z}/{x}/{y}";
  auto t = ParseTileRoute(c.target);
  if (!t) return ErrorResponse(t.error(), route);
  const std::string& ext = t->request.extension;
  const DemFormat f = ext == "png"   ? DemFormat::kPng
                      : ext == "tif" ? DemFormat::kGeoTiff
                                     : DemFormat::kF32;
  auto blob = c.ctx.service->DemTile(
      t->request.tile, f,
      t->mapbox ? mapping::DemEncoding::kMapbox : mapping::DemEncoding::kTerrarium,
      t->version.value_or(c.ctx.service->latest()));
  return TileResponse(c, blob, t->version.has_value(), f == DemFormat::kF32, route);
}

HttpResponse MeshTileRoute(const Call& c) {
  const std::string route = "/tiles/mesh/{z}/{x}/{y}";
  auto t = ParseTileRoute(c.target);
  if (!t) return ErrorResponse(t.error(), route);
  return TileResponse(
      c, c.ctx.service->MeshTile(t->request.tile, t->version.value_or(c.ctx.service->latest())),
      t->version.has_value(), false, route);
}

HttpResponse DiffTileRoute(const Call& c) {
  const std::string route = "/tiles/diff/{z}/{x}/{y}";
  auto t = ParseTileRoute(c.target);
  if (!t) return ErrorResponse(t.error(), route);
  const DiffFormat f = t->request.extension == "png" ? DiffFormat::kPng : DiffFormat::kF32;
  return TileResponse(c, c.ctx.service->DiffTile(t->request.tile, f, t->from, t->to), true,
                      f == DiffFormat::kF32, route);
}

HttpResponse StaticFile(const Call& c) {
  const std::string route = "static";
  namespace fs = std::filesystem;
  fs::path p = c.ctx.web_dir;
  // ParseTarget has refused "." and ".." segments and encoded slashes.
  for (const auto& s : c.target.segments) p /= s;
  std::error_code ec;
  if (c.target.segments.empty() || fs::is_directory(p, ec)) p /= "index.html";
  if (!fs::is_regular_file(p, ec)) return ErrorResponse(404, "not found", route);
  // A symbolic link is followed only to a file inside the web dir.
  const fs::path root = fs::canonical(c.ctx.web_dir, ec);
  const fs::path real = ec ? fs::path() : fs::canonical(p, ec);
  if (ec || std::mismatch(root.begin(), root.end(), real.begin(), real.end()).first != root.end())
    return ErrorResponse(404, "not found", route);
  const auto size = fs::file_size(real, ec);
  if (ec || size > kMaxStaticFileBytes) return ErrorResponse(404, "not found", route);
  std::ifstream in(real, std::ios::binary);
  std::string data((std::istreambuf_iterator<char>(in)), {});
  HttpResponse r;
  r.route = route;
  r.headers.emplace_back("Content-Type", ContentTypeOf(p.extension().string()));
  r.headers.emplace_back("Cache-Control", "no-cache");
  r.body = Text(std::move(data));
  return r;
}

void AddCommonHeaders(HttpResponse& r) {
  r.headers.emplace_back("Access-Control-Allow-Origin", "*");
  r.headers.emplace_back("Access-Control-Expose-Headers", "ETag");
  r.headers.emplace_back("X-Content-Type-Options", "nosniff");
}

}  // namespace routes

using namespace routes;

int StatusOf(ErrorCode code, ErrorSubject subject) {
  switch (code) {
    case ErrorCode::kInvalidArgument:
    case ErrorCode::kTruncated:
      return subject == ErrorSubject::kUploadedContent ? 422 : 400;
    case ErrorCode::kNotFound:
      return 404;
    case ErrorCode::kConflict:
      return 409;
    case ErrorCode::kUnsupported:
      return 415;
    case ErrorCode::kCorrupt:
      return subject == ErrorSubject::kUploadedContent ? 422 : 500;
    case ErrorCode::kIo:
    case ErrorCode::kInternal:
      return 500;
  }
  return 500;
}

HttpResponse ErrorResponse(int status, const std::string& message, const std::string& route) {
  static const std::map<int, const char*> kReasons = {
      {400, "bad request"},       {401, "unauthorized"},       {403, "forbidden"},
      {404, "not found"},         {405, "method not allowed"}, {409, "conflict"},
      {413, "payload too large"}, {415, "unsupported"},        {422, "unprocessable"},
      {426, "upgrade required"},  {431, "header too large"},   {500, "internal error"},
      {501, "not implemented"},   {503, "unavailable"},        {507, "insufficient storage"}};
  auto it = kReasons.find(status);
  HttpResponse r = Json({{"error",
                          {{"status", status},
                           {"code", it == kReasons.end() ? "error" : it->second},
                           {"message", message}}}},
                        route, status);
  if (status == 401) r.headers.emplace_back("WWW-Authenticate", "Bearer realm=\"strata\"");
  return r;
}

HttpResponse ErrorResponse(const Error& error, const std::string& route, ErrorSubject subject) {
  return ErrorResponse(StatusOf(error.code, subject), error.message, route);
}

std::string_view ReasonPhrase(int status) {
  switch (status) {
    case 100:
      return "Continue";
    case 101:
      return "Switching Protocols";
    case 200:
      return "OK";
    case 201:
      return "Created";
    case 202:
      return "Accepted";
    case 204:
      return "No Content";
    case 206:
      return "Partial Content";
    case 304:
      return "Not Modified";
    case 400:
      return "Bad Request";
    case 401:
      return "Unauthorized";
    case 403:
      return "Forbidden";
    case 404:
      return "Not Found";
    case 405:
      return "Method Not Allowed";
    case 409:
      return "Conflict";
    case 413:
      return "Payload Too Large";
    case 415:
      return "Unsupported Media Type";
    case 422:
      return "Unprocessable Entity";
    case 426:
      return "Upgrade Required";
    case 429:
      return "Too Many Requests";
    case 431:
      return "Request Header Fields Too Large";
    case 500:
      return "Internal Server Error";
    case 501:
      return "Not Implemented";
    case 503:
      return "Service Unavailable";
    case 507:
      return "Insufficient Storage";
    default:
      return "<unknown-status>";
  }
}

std::string SerializeHead(const HttpResponse& r, bool keep_alive) {
  std::string out;
  out.reserve(256);
  out += "HTTP/1.1 ";
  out += std::to_string(r.status);
  out += ' ';
  out += ReasonPhrase(r.status);
  out += "\r\nServer: strata\r\n";
  bool has_length = false;
  for (const auto& [k, v] : r.headers) {
    out += k;
    out += ": ";
    out += v;
    out += "\r\n";
    if (Lower(k) == "content-length") has_length = true;
  }
  if (!keep_alive) out += "Connection: close\r\n";
  // RFC 9110: no Content-Length on 1xx, 204 and 304 (Beast's prepare_payload).
  const bool bodiless = r.status < 200 || r.status == 204 || r.status == 304;
  if (!has_length && !bodiless) {
    out += "Content-Length: ";
    out += std::to_string(r.body ? r.body->size() : 0);
    out += "\r\n";
  }
  out += "\r\n";
  return out;
}

std::optional<Principal> Authenticate(const HttpRequest& req, const HandlerContext& ctx) {
  if (!ctx.auth) return std::nullopt;
  const std::string header = req.Header("authorization");  // BearerToken views into it
  auto token = BearerToken(header);
  if (!token) return std::nullopt;
  return ctx.auth->Authorize(*token);
}

std::optional<HttpResponse> AccessRefusal(const Route& route, const HttpRequest& req,
                                          const HandlerContext& ctx) {
  if (route.access == Access::kOpen) return std::nullopt;
  const bool reads_need_token = ctx.auth && ctx.auth->read_access() == ReadAccess::kToken;
  if (route.access == Access::kRead && !reads_need_token) return std::nullopt;
  const auto who = Authenticate(req, ctx);
  if (route.access == Access::kRead && !who)
    return ErrorResponse(401, "this server needs a token to read", "unauthorized");
  if (route.access == Access::kIngest && !who)
    return ErrorResponse(401, "this route needs a token with the ingest role", "unauthorized");
  if (route.access == Access::kIngest && !Allows(who->role, Role::kIngest))
    return ErrorResponse(403, "token '" + who->name + "' has no ingest role", "forbidden");
  return std::nullopt;
}

HttpResponse Answer(const HttpRequest& req, const Resolution& res, HandlerContext& ctx) {
  using Kind = Resolution::Kind;
  HttpResponse r;
  // The method as echoed in errors: a method is a token of any length (RFC 9110 9.1).
  const std::string method = req.method.substr(0, 16) + (req.method.size() > 16 ? "..." : "");
  const std::string target = req.target.substr(0, 200);
  switch (res.kind) {
    case Kind::kBadTarget:
      r = ErrorResponse(400, res.error, "unmatched");
      break;
    case Kind::kPreflight:  // CORS
      r.status = 204;
      r.route = "preflight";
      r.headers.emplace_back("Access-Control-Allow-Methods", "GET, HEAD, POST, OPTIONS");
      r.headers.emplace_back("Access-Control-Allow-Headers",
                             "Authorization, If-None-Match, Content-Type");
      r.headers.emplace_back("Access-Control-Max-Age", "86400");
      break;
    case Kind::kMethodNotAllowed:
      r = ErrorResponse(405, method + " is not allowed on " + target, "unmatched");
      break;
    case Kind::kStatic:
      // The web app's static files are open (they hold no data; its API calls carry the
      // token), so a browser can load the app of a token-protected server (SECURITY.md).
      r = StaticFile({req, ctx, res.target});
      break;
    case Kind::kNotFound:
      r = ErrorResponse(404, "no route for " + method + " " + target, "unmatched");
      break;
    case Kind::kRoute: {
      const Route& route = *res.route;
      if (auto refused = AccessRefusal(route, req, ctx)) {
        r = std::move(*refused);
      } else if (!route.handle) {  // served by the HTTP session itself
        r = route.body == BodyKind::kWebSocket
                ? ErrorResponse(426, std::string(route.name) + " is a WebSocket route",
                                std::string(route.name))
                : ErrorResponse(
                      405,
                      method + " " + std::string(route.name) + " is served by the HTTP server only",
                      std::string(route.name));
        if (route.body == BodyKind::kWebSocket) r.headers.emplace_back("Upgrade", "websocket");
      } else {
        r = route.handle({req, ctx, res.target});
        if (r.route.empty()) r.route = std::string(route.name);
      }
      break;
    }
  }
  AddCommonHeaders(r);
  if (req.method == "HEAD" && r.body) {  // the GET's length, no body
    r.headers.emplace_back("Content-Length", std::to_string(r.body->size()));
    r.body.reset();
  }
  return r;
}

HttpResponse HandleRequest(const HttpRequest& req, HandlerContext& ctx) {
  return Answer(req, Resolve(req.method, req.target, !ctx.web_dir.empty()), ctx);
}

}  // namespace strata::server
