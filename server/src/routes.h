/// @file routes.h
/// @brief Internal: what the request handler's route functions share (route_table.cpp has
/// the route table, handler.cpp the tile routes, api_routes.cpp the JSON API routes).
#pragma once

#include <memory>
#include <nlohmann/json.hpp>
#include <optional>
#include <string>

#include "strata/server/handler.h"
#include "strata/server/request_target.h"

namespace strata::server::routes {

/// The request being answered and its parsed target.
struct Call {
  const HttpRequest& req;
  HandlerContext& ctx;
  const Target& target;
};

std::shared_ptr<const std::string> Text(std::string s);
/// A JSON response (Content-Type application/json).
HttpResponse Json(const nlohmann::json& j, const std::string& route, int status = 200);
/// A decimal query parameter; nullopt if absent. kInvalidArgument if not a number.
Result<std::optional<int64_t>> Int(const Target& t, const char* key);

// The handlers of the route table (route_table.cpp). Each answers its own route only.
// Health, metrics and the tile routes (handler.cpp):
HttpResponse Healthz(const Call& c);
HttpResponse MetricsText(const Call& c);
HttpResponse DemTileRoute(const Call& c);
HttpResponse MeshTileRoute(const Call& c);
HttpResponse DiffTileRoute(const Call& c);
// The JSON API routes (api_routes.cpp):
HttpResponse Site(const Call& c);
HttpResponse DemTileJson(const Call& c);
HttpResponse MeshTileJson(const Call& c);
HttpResponse Versions(const Call& c);
HttpResponse Version(const Call& c);
HttpResponse Changes(const Call& c);
HttpResponse Diff(const Call& c);
HttpResponse Verify(const Call& c);
HttpResponse HeadRoute(const Call& c);
HttpResponse WsTicket(const Call& c);

}  // namespace strata::server::routes
