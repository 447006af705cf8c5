/// @file routes.h
/// @brief Internal: what the request handler's route functions share (handler.cpp has the
/// route table and the tile routes, api_routes.cpp the JSON API routes).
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

// The JSON API routes (api_routes.cpp).
HttpResponse Site(const Call& c);
HttpResponse TileJson(const Call& c, const std::string& layer);
HttpResponse Versions(const Call& c);
HttpResponse Version(const Call& c, bool changes);
HttpResponse Diff(const Call& c);
HttpResponse Verify(const Call& c);
HttpResponse WsTicket(const Call& c);

}  // namespace strata::server::routes
