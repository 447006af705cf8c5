// The route table (route_table.h) and the matching of a request against it.
#include "strata/server/route_table.h"

#include "routes.h"

namespace strata::server {

using namespace routes;

const std::vector<Route>& RouteTable() {
  // clang-format off
  static const std::vector<Route> kRoutes = {
      // method  pattern                                   name                              access          slow   cache  body
      {"GET",  {"healthz"},                                "/healthz",                       Access::kOpen,  false, false, BodyKind::kSmall, Healthz},
      {"GET",  {"metrics"},                                "/metrics",                       Access::kRead,  false, false, BodyKind::kSmall, MetricsText},
      {"GET",  {"api", "v1", "site"},                      "/api/v1/site",                   Access::kRead,  false, false, BodyKind::kSmall, Site},
      {"GET",  {"tiles", "dem.json"},                      "/tiles/dem.json",                Access::kRead,  false, false, BodyKind::kSmall, DemTileJson},
      {"GET",  {"tiles", "mesh.json"},                     "/tiles/mesh.json",               Access::kRead,  false, false, BodyKind::kSmall, MeshTileJson},
      {"GET",  {"api", "v1", "versions"},                  "/api/v1/versions",               Access::kRead,  false, false, BodyKind::kSmall, Versions},
      {"GET",  {"api", "v1", "versions", "*"},             "/api/v1/versions/{id}",          Access::kRead,  false, false, BodyKind::kSmall, Version},
      {"GET",  {"api", "v1", "versions", "*", "changes"},  "/api/v1/versions/{id}/changes",  Access::kRead,  false, false, BodyKind::kSmall, Changes},
      {"GET",  {"api", "v1", "diff"},                      "/api/v1/diff",                   Access::kRead,  true,  false, BodyKind::kSmall, Diff},
      {"GET",  {"api", "v1", "verify"},                    "/api/v1/verify",                 Access::kRead,  true,  false, BodyKind::kSmall, Verify},
      {"GET",  {"api", "v1", "head"},                      "/api/v1/head",                   Access::kRead,  false, false, BodyKind::kSmall, HeadRoute},
      {"GET",  {"tiles", "dem", "*", "*", "*"},            "/tiles/dem/{z}/{x}/{y}",         Access::kRead,  false, true,  BodyKind::kSmall, DemTileRoute},
      {"GET",  {"tiles", "mesh", "*", "*", "*"},           "/tiles/mesh/{z}/{x}/{y}",        Access::kRead,  false, true,  BodyKind::kSmall, MeshTileRoute},
      {"GET",  {"tiles", "diff", "*", "*", "*"},           "/tiles/diff/{z}/{x}/{y}",        Access::kRead,  true,  false, BodyKind::kSmall, DiffTileRoute},
      {"POST", {"api", "v1", "ws-ticket"},                 "/api/v1/ws-ticket",              Access::kOpen,  false, false, BodyKind::kSmall, WsTicket},
      {"POST", {"api", "v1", "ingest"},                    "/api/v1/ingest",                 Access::kIngest, false, false, BodyKind::kUpload, nullptr},
      {"GET",  {"ws"},                                     "/ws",                            Access::kRead,  false, false, BodyKind::kWebSocket, nullptr},
      {"GET",  {"ingest"},                                 "/ingest",                        Access::kIngest, false, false, BodyKind::kWebSocket, nullptr},
  };
  // clang-format on
  return kRoutes;
}

namespace {

bool MatchesPattern(const std::vector<std::string_view>& pattern, const Target& t) {
  if (pattern.size() != t.segments.size()) return false;
  for (size_t i = 0; i < pattern.size(); ++i)
    if (pattern[i] != "*" && pattern[i] != t.segments[i]) return false;
  return true;
}

}  // namespace

Resolution Resolve(std::string_view method, std::string_view target, bool static_files) {
  Resolution r;
  auto parsed = ParseTarget(target);
  if (!parsed) {
    r.kind = Resolution::Kind::kBadTarget;
    r.error = parsed.error().message;
    return r;
  }
  r.target = std::move(*parsed);
  if (method == "OPTIONS") {
    r.kind = Resolution::Kind::kPreflight;
    return r;
  }
  const std::string_view m = method == "HEAD" ? std::string_view("GET") : method;
  bool path_known = false;
  for (const Route& route : RouteTable()) {
    if (!MatchesPattern(route.pattern, r.target)) continue;
    path_known = true;
    if (m == route.method) {
      r.kind = Resolution::Kind::kRoute;
      r.route = &route;
      return r;
    }
  }
  if (path_known)
    r.kind = Resolution::Kind::kMethodNotAllowed;
  else if (m == "GET" && static_files)
    r.kind = Resolution::Kind::kStatic;
  else
    r.kind = Resolution::Kind::kNotFound;
  return r;
}

}  // namespace strata::server
