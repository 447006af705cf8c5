/// @file handler.h
/// @brief HTTP request handling as a pure function (STYLE.md: the Beast examples'
/// `handle_request`): a request in, a response out, no sockets, so every route, ETag/304
/// and error is testable directly. The routes are all registered in handler.cpp and
/// documented in the README.
#pragma once

#include <map>
#include <memory>
#include <optional>
#include <string>
#include <string_view>
#include <utility>
#include <vector>

#include "strata/server/auth.h"
#include "strata/server/metrics.h"
#include "strata/server/route_table.h"
#include "strata/server/tile_service.h"

namespace strata::server {

/// A request as the handler sees it. Header names are lower case.
struct HttpRequest {
  std::string method;  ///< "GET", "HEAD", "POST", "OPTIONS", ...
  std::string target;  ///< origin-form, e.g. "/tiles/dem/3/4/2.png?v=7"
  std::map<std::string, std::string> headers;
  std::string Header(const std::string& lower_name) const {
    auto it = headers.find(lower_name);
    return it == headers.end() ? std::string() : it->second;
  }
};

struct HttpResponse {
  int status = 200;
  std::vector<std::pair<std::string, std::string>> headers;
  std::shared_ptr<const std::string> body;  ///< may be null (no body)
  std::string route;                        ///< the route template, for metrics
};

/// What the handler works with; shared by all connections, every member thread-safe.
struct HandlerContext {
  TileService* service = nullptr;
  const Auth* auth = nullptr;  ///< null: reads open, no tokens
  TicketBook* tickets = nullptr;
  Metrics* metrics = nullptr;
  std::string web_dir;  ///< static files of the web app ("" = none)
  /// Base of absolute URLs (TileJSON's tile URLs). "" = "<scheme>://<Host>" when the
  /// request's Host is one of `allowed_hosts`, else `default_base`: a client never makes
  /// the server advertise a host it was not configured with (to a cache in front of it).
  std::string public_url;
  std::vector<std::string> allowed_hosts;  ///< lower case "host:port"
  std::string default_base = "http://127.0.0.1";
  bool tls = false;  ///< the scheme of Host-based URLs: https
  /// Immutable caching for version-pinned responses, seconds; `latest` gets short_max_age.
  int short_max_age_s = 5;
};

/// Answers one request: Resolve (route_table.h), then Answer. Never throws for bad
/// input: 4xx with a JSON error body ({"error": {"status", "code", "message"}}).
HttpResponse HandleRequest(const HttpRequest& request, HandlerContext& context);

/// Answers a request already resolved against the route table (the HTTP session resolves
/// once, to pick the thread, the body and the cache, then answers with this): the route's
/// access check, then its handler; the errors of a target that matched no route.
HttpResponse Answer(const HttpRequest& request, const Resolution& resolution,
                    HandlerContext& context);

/// The answer refusing `request` on `route` for its credentials (401, 403), or nothing if
/// they meet the route's access: the one access check, of Answer and of the HTTP session
/// (which refuses before it queues a slow route for the pool).
std::optional<HttpResponse> AccessRefusal(const Route& route, const HttpRequest& request,
                                          const HandlerContext& context);

/// The role a request's credentials carry (Authorization: Bearer), nullopt if none or
/// invalid. Used for the routes the handler does not serve itself (POST ingest, WS).
std::optional<Principal> Authenticate(const HttpRequest& request, const HandlerContext& context);

/// The status line and header block that HTTP/1.1 sends for `response` (`Server`, its
/// headers in order, `Connection: close` unless `keep_alive`, then `Content-Length` unless
/// it has one or its status has no body), ending in the blank line: byte for byte what
/// Beast's serializer writes for the same message (tested), built without Beast's field
/// container, so that the server can keep a whole serialized answer.
std::string SerializeHead(const HttpResponse& response, bool keep_alive);
/// HTTP's reason phrase for a status, as Beast spells it ("<unknown-status>" if none).
std::string_view ReasonPhrase(int status);

/// Whose bytes an Error is about, for its status: the request's own (target, query,
/// headers: 400 when malformed) or the content of an uploaded log (422 when malformed).
enum class ErrorSubject { kRequest, kUploadedContent };

/// A JSON error response.
HttpResponse ErrorResponse(int status, const std::string& message, const std::string& route);
/// The JSON error response of an Error: its status by StatusOf, its message.
HttpResponse ErrorResponse(const Error& error, const std::string& route,
                           ErrorSubject subject = ErrorSubject::kRequest);
/// The HTTP status of an ErrorCode (the one place they are mapped).
int StatusOf(ErrorCode code, ErrorSubject subject = ErrorSubject::kRequest);

}  // namespace strata::server
