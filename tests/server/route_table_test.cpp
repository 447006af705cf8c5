// The route table: one record per route, and the classification of a request by its
// decoded target (tests/BAD_INPUTS.md: encoded slow routes).
#include "strata/server/route_table.h"

#include <gtest/gtest.h>

#include <set>

#include "strata/server/handler.h"

namespace strata::server {
namespace {

using Kind = Resolution::Kind;

TEST(RouteTable, EveryRouteIsOneRecordWithAUniqueNameAndPath) {
  std::set<std::string_view> names;
  std::set<std::pair<std::string_view, std::vector<std::string_view>>> keys;
  for (const Route& r : RouteTable()) {
    EXPECT_TRUE(names.insert(r.name).second) << r.name;
    EXPECT_TRUE(keys.insert({r.method, r.pattern}).second) << r.name;
    EXPECT_TRUE(r.method == "GET" || r.method == "POST") << r.name;
    // The pure handler answers exactly the routes whose body it can read.
    EXPECT_EQ(r.handle != nullptr, r.body == BodyKind::kSmall) << r.name;
    // A cached answer skips the access check and the pool.
    if (r.cacheable) {
      EXPECT_FALSE(r.slow) << r.name;
    }
    if (r.body == BodyKind::kWebSocket) {
      EXPECT_EQ(r.method, "GET") << r.name;
    }
  }
}

const Route& RouteOf(std::string_view method, std::string_view target) {
  static const Route kNone{};
  const Resolution r = Resolve(method, target, false);
  EXPECT_EQ(r.kind, Kind::kRoute) << target;
  return r.route ? *r.route : kNone;
}

TEST(RouteTable, PercentEncodedTargetsAreClassifiedByTheirDecodedRoute) {
  // The slow routes, however their path is spelled: what dispatches them decides that
  // they run on the pool (the probe's GET /api/v1/%76erify ran on the event loop).
  for (const char* t : {"/api/v1/verify", "/api/v1/%76erify", "/api/v1/VERIFY"}) {
    const Resolution r = Resolve("GET", t, false);
    if (std::string_view(t) == "/api/v1/VERIFY") {  // paths are case-sensitive
      EXPECT_EQ(r.kind, Kind::kNotFound);
      continue;
    }
    ASSERT_EQ(r.kind, Kind::kRoute) << t;
    EXPECT_EQ(r.route->name, "/api/v1/verify");
    EXPECT_TRUE(r.route->slow) << t;
  }
  for (const char* t : {"/api/v1/d%69ff?from=1&to=2", "/api/%76%31/diff?from=1&to=2"}) {
    EXPECT_EQ(RouteOf("GET", t).name, "/api/v1/diff") << t;
    EXPECT_TRUE(RouteOf("GET", t).slow) << t;
  }
  for (const char* t : {"/tiles/diff/1/0/0.png?from=1&to=2", "/tiles/%64iff/1/0/0.png?from=1&to=2",
                        "/%74iles/d%69ff/1/0/0.f32?from=1&to=2"}) {
    EXPECT_EQ(RouteOf("GET", t).name, "/tiles/diff/{z}/{x}/{y}") << t;
    EXPECT_TRUE(RouteOf("GET", t).slow) << t;
  }
  // Hot tiles: fast and cacheable, encoded or not; HEAD is the GET's route.
  for (const char* t : {"/tiles/dem/3/4/2.png", "/tiles/%64em/3/4/2.png"}) {
    EXPECT_EQ(RouteOf("GET", t).name, "/tiles/dem/{z}/{x}/{y}") << t;
    EXPECT_FALSE(RouteOf("HEAD", t).slow);
    EXPECT_TRUE(RouteOf("HEAD", t).cacheable);
  }
  EXPECT_EQ(RouteOf("GET", "/tiles/mesh/3/4/2.glb").access, Access::kRead);
  EXPECT_EQ(RouteOf("GET", "/healthz").access, Access::kOpen);
  EXPECT_FALSE(RouteOf("GET", "/api/v1/site").cacheable);
}

TEST(RouteTable, UploadsAndWebSocketsAreRoutesToo) {
  const Route& post = RouteOf("POST", "/api/v1/%69ngest?name=a.slog");
  EXPECT_EQ(post.body, BodyKind::kUpload);
  EXPECT_EQ(post.access, Access::kIngest);
  EXPECT_EQ(RouteOf("GET", "/ws?ticket=abc").body, BodyKind::kWebSocket);
  EXPECT_EQ(RouteOf("GET", "/ingest").access, Access::kIngest);
  // Only the exact path: a prefix of a route is no route.
  EXPECT_EQ(Resolve("POST", "/api/v1/ingestion", false).kind, Kind::kNotFound);
  EXPECT_EQ(Resolve("GET", "/api/v1/ingest", false).kind, Kind::kMethodNotAllowed);
  EXPECT_EQ(Resolve("DELETE", "/tiles/dem/0/0/0.png", false).kind, Kind::kMethodNotAllowed);
}

TEST(RouteTable, WhatIsNoRoute) {
  const Resolution bad = Resolve("GET", "/tiles/%2e%2e/x", true);
  EXPECT_EQ(bad.kind, Kind::kBadTarget);
  EXPECT_NE(bad.error.find("dot segment"), std::string::npos) << bad.error;
  EXPECT_EQ(Resolve("OPTIONS", "/tiles/dem/0/0/0.png", false).kind, Kind::kPreflight);
  EXPECT_EQ(Resolve("GET", "/index.html", true).kind, Kind::kStatic);
  EXPECT_EQ(Resolve("GET", "/index.html", false).kind, Kind::kNotFound);
  EXPECT_EQ(Resolve("POST", "/index.html", true).kind, Kind::kNotFound);
}

TEST(RouteTable, TheHandlerTellsASessionRouteFromAMissingOne) {
  // Through the pure handler, a WebSocket route without an upgrade is 426 and an error
  // never echoes a long method whole.
  HandlerContext ctx;
  HttpRequest ws{"GET", "/ws", {}};
  const HttpResponse r = HandleRequest(ws, ctx);
  EXPECT_EQ(r.status, 426);
  HttpRequest odd{std::string(15000, 'M'), "/healthz", {}};
  const HttpResponse e = HandleRequest(odd, ctx);
  EXPECT_EQ(e.status, 405);
  ASSERT_TRUE(e.body);
  EXPECT_LT(e.body->size(), 400u) << e.body->substr(0, 200);
}

}  // namespace
}  // namespace strata::server
