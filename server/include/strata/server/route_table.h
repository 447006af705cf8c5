/// @file route_table.h
/// @brief The one table of the server's routes, and the matching of a request against it.
///
/// Every route is one record: method, path pattern, the route's name (its metrics label),
/// the access it needs, whether it is slow (run on the pool, capped) and cacheable (whole
/// answers kept by the event loop's response cache), and how its body is read. The HTTP
/// session classifies a request only through Resolve(), on the percent-decoded target,
/// so that "/api/v1/%76erify" is the verify route in every respect: its access, its
/// slowness and its handler. Nothing else in the server knows a route.
#pragma once

#include <optional>
#include <string>
#include <string_view>
#include <vector>

#include "strata/server/request_target.h"

namespace strata::server {

struct HttpResponse;
namespace routes {
struct Call;
}

/// How a route's request body is read and by whom.
enum class BodyKind {
  kSmall,      ///< a body of at most max_body_bytes into memory (usually none), then the handler
  kUpload,     ///< streamed to a staged file by the session (POST /api/v1/ingest)
  kWebSocket,  ///< a WebSocket upgrade, handed to a WebSocket session
};

/// What a route needs of a request's credentials.
enum class Access {
  kOpen,    ///< nothing (health, the ticket route, which checks its own token)
  kRead,    ///< a read token when the server's reads need one
  kIngest,  ///< a token with the ingest role, always
};

struct Route {
  std::string_view method;                ///< "GET" (also answers HEAD) or "POST"
  std::vector<std::string_view> pattern;  ///< decoded path segments; "*" = any one segment
  std::string_view name;                  ///< the route template, the metrics label
  Access access = Access::kRead;
  bool slow = false;       ///< seconds of work possible: on the pool, at most kMaxSlowRequests
  bool cacheable = false;  ///< a bodyless GET's whole answer may be kept by the response cache
  BodyKind body = BodyKind::kSmall;
  /// The pure handler (handler.cpp, api_routes.cpp); null where the session serves the
  /// route itself (uploads, WebSockets).
  HttpResponse (*handle)(const routes::Call&) = nullptr;
};

/// Every route, in matching order.
const std::vector<Route>& RouteTable();

/// A request matched against the table.
struct Resolution {
  enum class Kind {
    kBadTarget,         ///< the target does not parse (400; `error` says why)
    kPreflight,         ///< OPTIONS: CORS preflight (204)
    kRoute,             ///< `route` is set
    kMethodNotAllowed,  ///< a route has the path, none the method (405)
    kStatic,            ///< a GET of no route, served from the web app's files
    kNotFound,          ///< no route and no web app (404)
  };
  Kind kind = Kind::kNotFound;
  Target target;                 ///< the parsed target (empty for kBadTarget)
  std::string error;             ///< kBadTarget: ParseTarget's message
  const Route* route = nullptr;  ///< kRoute: the matched record
};

/// Parses `target` (ParseTarget) and matches it, with `method` (HEAD as GET), against
/// the table. `static_files`: whether a GET of no route falls back to the web app.
Resolution Resolve(std::string_view method, std::string_view target, bool static_files);

}  // namespace strata::server
