// The real server over 127.0.0.1 on an ephemeral port, read side: TileJSON and tiles,
// version-pinned caching, 304 on a keep-alive connection, limits, malformed targets and
// pipelining. (WebSocket push, HTTP ingest, auth and graceful stop: server_live_ws_test.cpp.)
#include <cmath>
#include <cstring>
#include <map>
#include <set>
#include <sstream>

#include "live_server.h"
#include "strata/server/handler.h"

namespace strata::server::live {
namespace {

/// `target_template` with {z}, {x}, {y} replaced.
std::string TileTarget(std::string target_template, const TileId& t) {
  for (const auto& [key, value] :
       {std::pair{"{z}", t.z}, std::pair{"{x}", t.x}, std::pair{"{y}", t.y}}) {
    const auto at = target_template.find(key);
    if (at != std::string::npos) target_template.replace(at, 3, std::to_string(value));
  }
  return target_template;
}

std::string DemTarget(const TileId& t, const std::string& ext, const std::string& query = "") {
  return "/tiles/dem/" + t.ToString() + "." + ext + query;
}

/// The native-zoom DEM tiles a version wrote.
std::set<TileId> ChangedDem(Client& c, int64_t version, int native_zoom) {
  const Response r = c.Get("/api/v1/versions/" + std::to_string(version) + "/changes");
  EXPECT_EQ(r.result_int(), 200) << r.body();
  std::set<TileId> out;
  for (const auto& t : json::parse(r.body())["changed"].value("dem", json::array()))
    if (t[0] == native_zoom) out.insert({t[0], t[1], t[2]});
  return out;
}

std::string Header(const Response& r, http::field f) { return std::string(r[f]); }

/// What Beast's serializer writes for `r` (what the server used before it serialized
/// heads itself).
std::string BeastHead(const HttpResponse& r, bool keep_alive) {
  http::response<http::string_body> res;
  res.result(static_cast<unsigned>(r.status));
  res.version(11);
  res.set(http::field::server, "strata");
  for (const auto& [k, v] : r.headers) res.insert(k, v);
  if (r.body) res.body() = *r.body;
  res.keep_alive(keep_alive);
  if (res.find(http::field::content_length) == res.end()) res.prepare_payload();
  // Beast 1.74 writes "Content-Length: 0" on a 204 and a 304, which RFC 9110 forbids on a
  // 204 (section 8.6) and which on a 304 would misstate the tile's length: left out.
  if (r.status == 204 || r.status == 304) res.erase(http::field::content_length);
  std::ostringstream os;
  os << res.base();
  return os.str();
}

TEST(SerializeHead, IsWhatBeastWritesByteForByte) {
  const auto body = std::make_shared<const std::string>(std::string(20000, 'x'));
  std::vector<HttpResponse> cases;
  cases.push_back({200,
                   {{"ETag", "\"ab12\""},
                    {"Cache-Control", "public, max-age=31536000, immutable"},
                    {"Content-Type", "image/png"},
                    {"Access-Control-Allow-Origin", "*"}},
                   body,
                   "/tiles/dem/{z}/{x}/{y}"});
  cases.push_back({204, {{"Cache-Control", "public, max-age=5"}}, nullptr, ""});
  cases.push_back({304, {{"ETag", "\"ab12\""}, {"Vary", "Accept-Encoding"}}, nullptr, ""});
  cases.push_back({200, {{"Content-Length", "20000"}}, nullptr, ""});     // a HEAD's answer
  cases.push_back({200, {}, std::make_shared<const std::string>(), ""});  // empty body
  for (int status : {201, 400, 401, 403, 404, 405, 409, 413, 415, 431, 500, 503})
    cases.push_back(ErrorResponse(status, "what went wrong", "unmatched"));
  for (const HttpResponse& r : cases)
    for (bool keep_alive : {true, false})
      EXPECT_EQ(SerializeHead(r, keep_alive), BeastHead(r, keep_alive))
          << r.status << " keep-alive " << keep_alive;
}

TEST_F(LiveServer, TileJsonThenATileInsideItsBounds) {
  auto server = Start();
  ASSERT_TRUE(server);
  Client c(server->port());
  const std::string host = "127.0.0.1:" + std::to_string(server->port());
  const Response tj = c.Get("/tiles/dem.json", {{"Host", host}});
  ASSERT_EQ(tj.result_int(), 200) << tj.body();
  const json j = json::parse(tj.body());
  EXPECT_EQ(j["tilejson"], "3.0.0");
  EXPECT_EQ(j["version"], std::to_string(versions_));
  // The tile URL is absolute, built from the Host header.
  const std::string url = j["tiles"][0], prefix = "http://" + host;
  ASSERT_EQ(url.rfind(prefix + "/tiles/dem/{z}/{x}/{y}.png", 0), 0u) << url;
  ASSERT_EQ(j["bounds"].size(), 4u);
  EXPECT_EQ(j["maxzoom"], 21);  // 0.1 m DEM cells at 40.7 N
  const TileId t = CentreTile(j);
  const Response png = c.Get(TileTarget(url.substr(prefix.size()), t));
  ASSERT_EQ(png.result_int(), 200) << png.body();
  EXPECT_EQ(Header(png, http::field::content_type), "image/png");
  ASSERT_GE(png.body().size(), 8u);
  EXPECT_EQ(png.body().compare(0, 8, "\x89PNG\r\n\x1a\n", 8), 0);
  const std::string etag = Header(png, http::field::etag);
  EXPECT_GE(etag.size(), 3u);
  EXPECT_EQ(etag.front(), '"');
  EXPECT_EQ(etag.back(), '"');
  // The same tile as float32 elevations: whole, and observed in the pit's middle, at
  // heights of the simulated pit (rim 2 m below the datum, 10 m deep).
  const Response f32 = c.Get(DemTarget(t, "f32"));
  ASSERT_EQ(f32.result_int(), 200) << f32.body();
  ASSERT_EQ(f32.body().size(), 256u * 256u * 4u);
  std::vector<float> z(256 * 256);
  std::memcpy(z.data(), f32.body().data(), f32.body().size());
  size_t finite = 0;
  for (float v : z) {
    EXPECT_FALSE(std::isinf(v));
    if (!std::isfinite(v)) continue;
    ++finite;
    EXPECT_GT(v, -20.f);
    EXPECT_LT(v, 0.f);
  }
  EXPECT_GT(finite, z.size() / 2);
  EXPECT_NE(Header(f32, http::field::etag), etag);
}

TEST_F(LiveServer, PinnedVersionsAreImmutableLatestIsShortLived) {
  auto server = Start();
  ASSERT_TRUE(server);
  Client c(server->port());
  const json tj = json::parse(c.Get("/tiles/dem.json").body());
  const int native = tj["maxzoom"];
  // A tile version 1 wrote that a later version changed again.
  const std::set<TileId> first = ChangedDem(c, 1, native);
  std::optional<TileId> tile;
  for (int64_t v = versions_; v >= 2 && !tile; --v)
    for (const TileId& t : ChangedDem(c, v, native))
      if (first.count(t)) tile = t;
  ASSERT_TRUE(tile) << "no tile of version 1 changed later";

  const Response pinned = c.Get(DemTarget(*tile, "png", "?v=1"));
  ASSERT_EQ(pinned.result_int(), 200) << pinned.body();
  EXPECT_EQ(Header(pinned, http::field::cache_control), "public, max-age=31536000, immutable");
  const Response latest = c.Get(DemTarget(*tile, "png"));
  ASSERT_EQ(latest.result_int(), 200) << latest.body();
  const std::string cache = Header(latest, http::field::cache_control);
  ASSERT_EQ(cache.rfind("public, max-age=", 0), 0u) << cache;
  EXPECT_LE(std::stoi(cache.substr(16)), 60) << cache;
  EXPECT_EQ(cache.find("immutable"), std::string::npos);
  EXPECT_NE(pinned.body(), latest.body());
  EXPECT_NE(Header(pinned, http::field::etag), Header(latest, http::field::etag));
  // Pinned to the latest id: the same bytes as latest, but immutable.
  const Response same = c.Get(DemTarget(*tile, "png", "?v=" + std::to_string(versions_)));
  EXPECT_EQ(same.body(), latest.body());
  EXPECT_EQ(Header(same, http::field::cache_control), "public, max-age=31536000, immutable");

  const Response missing = c.Get(DemTarget(*tile, "png", "?v=99"));
  EXPECT_EQ(missing.result_int(), 404);
  EXPECT_EQ(Header(missing, http::field::content_type), "application/json");
  EXPECT_EQ(json::parse(missing.body())["error"]["status"], 404) << missing.body();
}

TEST_F(LiveServer, NotModifiedOnAKeepAliveConnection) {
  auto server = Start();
  ASSERT_TRUE(server);
  Client c(server->port());
  const json tj = json::parse(c.Get("/tiles/dem.json").body());
  const TileId t = *ChangedDem(c, 2, tj["maxzoom"]).begin();
  const Response first = c.Get(DemTarget(t, "png", "?v=2"));
  ASSERT_EQ(first.result_int(), 200);
  ASSERT_TRUE(first.keep_alive());
  const std::string etag = Header(first, http::field::etag);
  ASSERT_FALSE(etag.empty());
  // The second request on the same socket.
  const Response again = c.Get(DemTarget(t, "png", "?v=2"), {{"If-None-Match", etag}});
  EXPECT_EQ(again.result_int(), 304);
  EXPECT_TRUE(again.body().empty());
  EXPECT_EQ(Header(again, http::field::etag), etag);
  EXPECT_TRUE(again.keep_alive());
  // Another version's ETag does not match: the bytes again, still on the same socket.
  const Response other = c.Get(DemTarget(t, "png", "?v=1"), {{"If-None-Match", etag}});
  EXPECT_EQ(other.result_int(), 200);
  EXPECT_FALSE(other.body().empty());
}

TEST_F(LiveServer, LimitsAndMalformedTargets) {
  const auto [ingest_token, read_token] = MakeTokens("limits.json", ReadAccess::kOpen);
  ServerOptions o;
  o.auth_file = AuthPath("limits.json");
  o.max_header_bytes = 2048;
  o.max_body_bytes = 1024;
  o.max_ingest_bytes = 4096;
  auto server = Start(o);
  ASSERT_TRUE(server);
  const uint16_t port = server->port();
  {  // A body over max_body_bytes on any request but an ingest.
    Client c(port);
    const Response r =
        c.Send(Request(http::verb::get, "/healthz", {}, std::string(o.max_body_bytes + 1, 'x')));
    EXPECT_EQ(r.result_int(), 413) << r.body();
    EXPECT_EQ(json::parse(r.body())["error"]["status"], 413);
  }
  {  // One at the limit is read (and ignored by GET /healthz).
    Client c(port);
    const Response r =
        c.Send(Request(http::verb::get, "/healthz", {}, std::string(o.max_body_bytes, 'x')));
    EXPECT_EQ(r.result_int(), 200) << r.body();
  }
  {  // An ingest over max_ingest_bytes: refused from its Content-Length, before the body.
    Client c(port);
    c.WriteRaw("POST /api/v1/ingest HTTP/1.1\r\nHost: x\r\nAuthorization: Bearer " + ingest_token +
               "\r\nContent-Length: 100000\r\n\r\n");
    const Response r = c.Read();
    EXPECT_EQ(r.result_int(), 413) << r.body();
    EXPECT_FALSE(r.keep_alive());
  }
  {  // The same, chunked: refused at the first chunk over the limit.
    Client c(port);
    c.WriteRaw("POST /api/v1/ingest HTTP/1.1\r\nHost: x\r\nAuthorization: Bearer " + ingest_token +
               "\r\nTransfer-Encoding: chunked\r\n\r\n2000\r\n" + std::string(0x2000, 'x') +
               "\r\n0\r\n\r\n");
    const Response r = c.Read();
    EXPECT_EQ(r.result_int(), 413) << r.body();
  }
  {  // A header over max_header_bytes.
    Client c(port);
    c.WriteRaw("GET /healthz HTTP/1.1\r\nHost: x\r\nX-Pad: " +
               std::string(o.max_header_bytes, 'a') + "\r\n\r\n");
    beast::error_code ec;
    const Response r = c.Read(&ec);
    ASSERT_FALSE(ec) << ec.message();
    EXPECT_EQ(r.result_int(), 431) << r.body();
    EXPECT_FALSE(r.keep_alive());
    EXPECT_EQ(c.ReadEnd(), net::error::eof);
  }
  // Malformed targets as sent, each a 400 with a JSON error, the connection kept.
  Client c(port);
  for (const char* target :
       {"/tiles/dem/%2e%2e/0/0.png", "/tiles/dem/-1/0/0.png", "/tiles/dem/99999999999/0/0.png",
        "/tiles/dem/3/8/0.png", "/tiles/dem/01/0/0.png", "/tiles//dem.json", "/api/v1/versions/x",
        "/tiles/dem/1/0/0.png?v=one"}) {
    c.WriteRaw(std::string("GET ") + target + " HTTP/1.1\r\nHost: x\r\n\r\n");
    const Response r = c.Read();
    EXPECT_EQ(r.result_int(), 400) << target << " " << r.body();
    EXPECT_EQ(json::parse(r.body())["error"]["status"], 400) << target;
    EXPECT_TRUE(r.keep_alive()) << target;
  }
  EXPECT_EQ(c.Get("/healthz").result_int(), 200);
}

TEST_F(LiveServer, HundredPipelinedRequestsAnsweredInOrder) {
  auto server = Start();
  ASSERT_TRUE(server);
  Client c(server->port());
  const json tj = json::parse(c.Get("/tiles/dem.json").body());
  const TileId t = *ChangedDem(c, 1, tj["maxzoom"]).begin();
  // Every third request a tile (binary bodies between the JSON ones).
  auto target = [&](int i) {
    const int64_t v = i % versions_ + 1;
    return i % 3 == 2 ? DemTarget(t, "png", "?v=" + std::to_string(v))
                      : "/api/v1/versions/" + std::to_string(v);
  };
  std::string all;
  for (int i = 0; i < 100; ++i) {
    std::ostringstream req;
    req << Request(http::verb::get, target(i));
    all += req.str();
  }
  c.WriteRaw(all);  // all 100 before reading any response
  std::map<int64_t, std::string> etag_of_version;
  for (int i = 0; i < 100; ++i) {
    const Response r = c.Read();
    ASSERT_EQ(r.result_int(), 200) << i << " " << target(i);
    ASSERT_TRUE(r.keep_alive()) << i;
    const int64_t v = i % versions_ + 1;
    if (i % 3 == 2) {
      EXPECT_EQ(Header(r, http::field::content_type), "image/png") << i;
      // The same tile and version as three requests before: the same bytes.
      const auto it = etag_of_version.emplace(v, Header(r, http::field::etag)).first;
      EXPECT_EQ(it->second, Header(r, http::field::etag)) << i;
    } else {
      EXPECT_EQ(json::parse(r.body())["id"], v) << i;
    }
  }
}

TEST_F(LiveServer, ATileIsAnsweredWhileADiffIsComputed) {
  ServerOptions o;
  o.threads = 1;  // one I/O thread: a diff computed on it would hold every tile up
  auto server = Start(o);
  ASSERT_TRUE(server);
  Client diff(server->port()), tiles(server->port()), probe(server->port());
  const auto tile = CentreTile(json::parse(tiles.Get("/tiles/dem.json").body()));
  const auto diff_running = [&] {
    return probe.Get("/metrics").body().find("\nstrata_slow_requests 1") != std::string::npos;
  };
  // The first diff of two versions reconstructs both: hundreds of milliseconds.
  diff.Write(Request(http::verb::get, "/api/v1/diff?from=1&to=" + std::to_string(versions_)));
  const auto deadline = std::chrono::steady_clock::now() + 60s;
  while (!diff_running()) {
    ASSERT_LT(std::chrono::steady_clock::now(), deadline) << "the diff was never taken on";
    std::this_thread::sleep_for(2ms);
  }
  const Response t = tiles.Get(DemTarget(tile, "png", "?v=1"));
  const bool still_running = diff_running();  // the tile came while the diff was computed
  const Response d = diff.Read();
  ASSERT_EQ(t.result_int(), 200);
  ASSERT_EQ(d.result_int(), 200) << d.body();
  EXPECT_TRUE(json::parse(d.body()).contains("net_m3")) << d.body();
  EXPECT_TRUE(still_running) << "the tile waited for the diff";
}

}  // namespace
}  // namespace strata::server::live
