// The real server over 127.0.0.1, write and push side: WS /ws subscribers told of a
// version a POST /api/v1/ingest committed, auth refusals (HTTP, subprotocol tokens,
// one-time tickets) and graceful stop.
#include <algorithm>
#include <future>

#include "live_server.h"
#include "strata/ingest/log_format.h"
#include "strata/mapping/store.h"

namespace strata::server::live {
namespace {

http::request<http::string_body> IngestRequest(const std::string& token, std::string body) {
  Headers h = {{"Content-Type", "application/octet-stream"}};
  if (!token.empty()) h.emplace_back("Authorization", "Bearer " + token);
  return Request(http::verb::post, "/api/v1/ingest", h, std::move(body));
}

int64_t Latest(uint16_t port) {
  Client c(port);
  return json::parse(c.Get("/api/v1/versions?limit=1").body())["latest"];
}

/// Sends a ping and reads up to the pong: the server has then joined the session and
/// handled every message sent before.
void Sync(WsClient& ws) {
  ws.Send(R"({"type":"ping"})");
  json m;
  do m = ws.Receive();
  while (m["type"] != "pong");
}

TEST_F(LiveServer, WsSubscriberHearsOfTheVersionAPostedLogCommitted) {
  const std::string store = CopyStore("store-ws");
  const std::string token = MakeTokens("ws.json", ReadAccess::kOpen).first;
  ServerOptions o;
  o.store_dir = store;
  o.auth_file = AuthPath("ws.json");
  auto server = Start(o);
  ASSERT_TRUE(server);
  const uint16_t port = server->port();
  WsClient ws(port);
  beast::error_code ec;
  const auto hs = ws.Handshake("/ws", "strata.v1", ec);
  ASSERT_FALSE(ec) << ec.message();
  EXPECT_EQ(hs[http::field::sec_websocket_protocol], "strata.v1");
  ws.Send(R"({"type":"subscribe","layers":["dem"]})");
  Sync(ws);

  // The site's top tile (the pyramid's one tile at its lowest zoom, which every version
  // changes), unpinned, twice: the second answer comes from the server's response cache.
  Client c(port, 60s);
  const json tj = json::parse(c.Get("/tiles/dem.json").body());
  json top_zoom = tj;
  top_zoom["maxzoom"] = tj["minzoom"];
  const TileId top = CentreTile(top_zoom);
  const std::string top_target = "/tiles/dem/" + top.ToString() + ".png";
  const Response before = c.Get(top_target);
  ASSERT_EQ(before.result_int(), 200) << before.body();
  EXPECT_EQ(c.Get(top_target).body(), before.body());

  const std::string log = ReadFile(SecondLog());
  ASSERT_GT(log.size(), size_t{1} << 20);  // well over the default max_body_bytes
  const Response posted = c.Send(IngestRequest(token, log));
  ASSERT_EQ(posted.result_int(), 201) << posted.body();
  const json summary = json::parse(posted.body());
  ASSERT_EQ(summary["versions"].size(), 1u) << summary;
  const int64_t id = summary["versions"][0];
  EXPECT_EQ(id, versions_ + 1);
  EXPECT_FALSE(summary["already_ingested"].get<bool>());

  // Pushed before the POST was answered: there within a few seconds.
  const auto t0 = std::chrono::steady_clock::now();
  const json m = ws.Receive();
  EXPECT_LT(std::chrono::steady_clock::now() - t0, 5s);
  ASSERT_EQ(m["type"], "version") << m;
  EXPECT_EQ(m["id"], id);
  ASSERT_TRUE(m["changed"].contains("dem")) << m;
  EXPECT_EQ(m["changed"].size(), 1u) << "subscribed to dem only: " << m;
  ASSERT_FALSE(m["changed"]["dem"].empty());
  for (const auto& t : m["changed"]["dem"]) {
    ASSERT_EQ(t.size(), 3u);
    EXPECT_TRUE(IsValidTile({t[0], t[1], t[2]})) << t;
  }
  EXPECT_EQ(Latest(port), id);
  // The version wrote mesh tiles too, which the subscription left out.
  const json changes =
      json::parse(c.Get("/api/v1/versions/" + std::to_string(id) + "/changes").body());
  EXPECT_TRUE(changes["changed"].contains("mesh")) << changes;
  EXPECT_EQ(changes["changed"]["dem"], m["changed"]["dem"]);
  // The unpinned top tile is the new version's now, not the cached answer of the old one.
  ASSERT_NE(std::find(m["changed"]["dem"].begin(), m["changed"]["dem"].end(),
                      json::array({top.z, top.x, top.y})),
            m["changed"]["dem"].end());
  const Response after = c.Get(top_target);
  ASSERT_EQ(after.result_int(), 200);
  EXPECT_NE(after.body(), before.body());
  EXPECT_EQ(after.body(), c.Get(top_target + "?v=" + std::to_string(id)).body());
  EXPECT_EQ(before.body(), c.Get(top_target + "?v=" + std::to_string(versions_)).body());

  // The same log again: found, not ingested twice.
  const Response again = c.Send(IngestRequest(token, log));
  ASSERT_EQ(again.result_int(), 200) << again.body();
  const json s2 = json::parse(again.body());
  EXPECT_TRUE(s2["already_ingested"].get<bool>());
  EXPECT_EQ(s2["log_sha256"], summary["log_sha256"]);
  EXPECT_EQ(s2["versions"], summary["versions"]);
  EXPECT_EQ(Latest(port), id);
}

TEST_F(LiveServer, AuthRefusalsWithOpenReads) {
  const auto [ingest_token, read_token] = MakeTokens("open.json", ReadAccess::kOpen);
  ServerOptions o;
  o.auth_file = AuthPath("open.json");
  auto server = Start(o);
  ASSERT_TRUE(server);
  Client c(server->port());
  EXPECT_EQ(c.Get("/tiles/dem.json").result_int(), 200);  // reads need nothing
  {
    Client c(server->port());
    const Response r = c.Send(IngestRequest("", "x"));
    EXPECT_EQ(r.result_int(), 401) << r.body();
    EXPECT_EQ(r[http::field::www_authenticate], "Bearer realm=\"strata\"");
  }
  {
    Client c(server->port());
    const Response r = c.Send(IngestRequest(read_token, "x"));
    EXPECT_EQ(r.result_int(), 403) << r.body();
    EXPECT_EQ(json::parse(r.body())["error"]["status"], 403);
  }
  {
    Client c(server->port());
    const Response r = c.Send(IngestRequest("not-a-token", "x"));
    EXPECT_EQ(r.result_int(), 401) << r.body();
  }
  WsClient ws(server->port());  // and the WebSocket needs nothing either
  beast::error_code ec;
  ws.Handshake("/ws", "strata.v1", ec);
  EXPECT_FALSE(ec) << ec.message();
}

TEST_F(LiveServer, AuthRefusalsWithTokenReads) {
  const auto [ingest_token, read_token] = MakeTokens("closed.json", ReadAccess::kToken);
  ServerOptions o;
  o.auth_file = AuthPath("closed.json");
  auto server = Start(o);
  ASSERT_TRUE(server);
  const uint16_t port = server->port();
  Client c(port);
  const Headers bearer = {{"Authorization", "Bearer " + read_token}};
  EXPECT_EQ(c.Get("/tiles/dem.json").result_int(), 401);
  const Response tj = c.Get("/tiles/dem.json", bearer);
  ASSERT_EQ(tj.result_int(), 200) << tj.body();
  const std::string tile = "/tiles/dem/" + CentreTile(json::parse(tj.body())).ToString() + ".png";
  const Response anonymous = c.Get(tile);
  EXPECT_EQ(anonymous.result_int(), 401) << anonymous.body();
  EXPECT_EQ(json::parse(anonymous.body())["error"]["status"], 401);
  EXPECT_EQ(c.Get(tile, {{"Authorization", "Bearer " + ingest_token}}).result_int(), 200);
  EXPECT_EQ(c.Get(tile, bearer).result_int(), 200);
  EXPECT_EQ(c.Get("/healthz").result_int(), 200);  // health needs nothing

  {  // No token: the upgrade is refused with a 401.
    WsClient ws(port);
    beast::error_code ec;
    ws.Handshake("/ws", "strata.v1", ec);
    EXPECT_EQ(ec, websocket::error::upgrade_declined) << ec.message();
    const Response r = RawUpgrade(port, "/ws", "strata.v1");
    EXPECT_EQ(r.result_int(), 401) << r.body();
    EXPECT_EQ(json::parse(r.body())["error"]["status"], 401);
  }
  // A wrong token likewise; a right one without strata.v1 is a bad request.
  EXPECT_EQ(RawUpgrade(port, "/ws", "strata.v1, bearer.wrong").result_int(), 401);
  EXPECT_EQ(RawUpgrade(port, "/ws", "bearer." + read_token).result_int(), 400);
  {  // The token in the subprotocol: accepted, and only strata.v1 echoed.
    WsClient ws(port);
    beast::error_code ec;
    const auto r = ws.Handshake("/ws", "strata.v1, bearer." + read_token, ec);
    ASSERT_FALSE(ec) << ec.message();
    EXPECT_EQ(r.result_int(), 101);
    EXPECT_EQ(r[http::field::sec_websocket_protocol], "strata.v1");
    Sync(ws);
  }
  // A ticket from an authenticated call: good once.
  EXPECT_EQ(c.Send(Request(http::verb::post, "/api/v1/ws-ticket")).result_int(), 401);
  const Response issued = c.Send(Request(http::verb::post, "/api/v1/ws-ticket", bearer));
  ASSERT_EQ(issued.result_int(), 200) << issued.body();
  const std::string ticket = json::parse(issued.body())["ticket"];
  {
    WsClient ws(port);
    beast::error_code ec;
    const auto r = ws.Handshake("/ws?ticket=" + ticket, "strata.v1", ec);
    ASSERT_FALSE(ec) << ec.message();
    EXPECT_EQ(r[http::field::sec_websocket_protocol], "strata.v1");
    Sync(ws);
  }
  {
    WsClient ws(port);
    beast::error_code ec;
    ws.Handshake("/ws?ticket=" + ticket, "strata.v1", ec);
    EXPECT_EQ(ec, websocket::error::upgrade_declined) << ec.message();
  }
  EXPECT_EQ(RawUpgrade(port, "/ws?ticket=" + ticket, "strata.v1").result_int(), 401);
}

TEST_F(LiveServer, StopFinishesAnInFlightIngestAndClosesIdleConnections) {
  const std::string store = CopyStore("store-stop");
  const std::string token = MakeTokens("stop.json", ReadAccess::kOpen).first;
  ServerOptions o;
  o.store_dir = store;
  o.auth_file = AuthPath("stop.json");
  o.shutdown_grace = 30s;  // longer than the ingest takes, even on a loaded machine
  auto server = Start(o);
  ASSERT_TRUE(server);
  const uint16_t port = server->port();
  WsClient ws(port);
  beast::error_code ec;
  ws.Handshake("/ws", "strata.v1", ec);
  ASSERT_FALSE(ec) << ec.message();
  Sync(ws);
  Client idle(port);
  ASSERT_TRUE(idle.Get("/healthz").keep_alive());

  // An ingest (a few seconds of localization and integration) in flight.
  const std::string log = ReadFile(SecondLog());
  Client busy(port, 60s);
  busy.Write(IngestRequest(token, log));
  auto answer = std::async(std::launch::async, [&] {
    beast::error_code e;
    Response r = busy.Read(&e);
    return std::pair{std::chrono::steady_clock::now(), e ? -1 : r.result_int()};
  });
  // Stop once the upload is in and the ingest accepted (a fixed wait was too short for
  // the upload under the sanitizers on a loaded machine: Stop then refused it with 503).
  {
    Client probe(port);
    const auto deadline = std::chrono::steady_clock::now() + 60s;
    while (probe.Get("/metrics").body().find("\nstrata_ingests_pending 1") == std::string::npos) {
      ASSERT_LT(std::chrono::steady_clock::now(), deadline) << "the ingest was never accepted";
      std::this_thread::sleep_for(20ms);
    }
  }
  const auto stop_at = std::chrono::steady_clock::now();
  std::thread stopper([&] { server->Stop(); });
  stopper.join();

  // The idle connection and the subscriber are let go at once.
  EXPECT_EQ(idle.ReadEnd(), net::error::eof);
  EXPECT_EQ(ws.ReceiveError(), websocket::error::closed);
  EXPECT_EQ(ws.stream().reason().code, websocket::close_code::going_away);
  const auto let_go = std::chrono::steady_clock::now();
  // The ingest finishes and is answered; then the server stops within the grace period.
  ASSERT_EQ(answer.wait_for(o.shutdown_grace), std::future_status::ready);
  const auto [answered_at, status] = answer.get();
  EXPECT_EQ(status, 201);
  EXPECT_GT(answered_at, stop_at) << "the ingest was not in flight when Stop() was called";
  EXPECT_LT(let_go, answered_at) << "idle connections waited for the ingest";
  server->Wait();  // once the ingest is answered, not at the end of the grace period
  const auto waited = std::chrono::steady_clock::now();
  EXPECT_LT(waited - answered_at, 2s);
  EXPECT_LT(waited - stop_at, o.shutdown_grace);
  auto reopened = mapping::OpenSqliteStore(store, mapping::OpenMode::kRead);
  ASSERT_TRUE(reopened.ok());
  auto versions = (*reopened)->Versions();
  ASSERT_TRUE(versions.ok());
  EXPECT_EQ(static_cast<int64_t>(versions->size()), versions_ + 1);
}

TEST_F(LiveServer, StopFinishesAnInFlightDiff) {
  ServerOptions o;
  o.shutdown_grace = 30000ms;
  auto server = Start(o);
  ASSERT_TRUE(server);
  Client busy(server->port());
  busy.Write(Request(http::verb::get, "/api/v1/diff?from=1&to=" + std::to_string(versions_)));
  auto answer = std::async(std::launch::async, [&] {
    beast::error_code e;
    Response r = busy.Read(&e);
    return std::tuple{std::chrono::steady_clock::now(), e ? -1 : r.result_int(), r.body()};
  });
  {  // Stop once the diff is under way (a fixed wait could come before the request was read)
    Client probe(server->port());
    const auto deadline = std::chrono::steady_clock::now() + 60s;
    while (probe.Get("/metrics").body().find("\nstrata_slow_requests 1") == std::string::npos) {
      ASSERT_LT(std::chrono::steady_clock::now(), deadline) << "the diff was never taken on";
      std::this_thread::sleep_for(5ms);
    }
  }
  const auto stop_at = std::chrono::steady_clock::now();
  server->Stop();
  const auto [answered_at, status, body] = answer.get();
  EXPECT_EQ(status, 200);
  EXPECT_GT(answered_at, stop_at) << "the diff was not in flight when Stop() was called";
  const json d = json::parse(body);
  EXPECT_EQ(d["to"], versions_);
  EXPECT_FALSE(d["changed_tiles"].empty());
  EXPECT_EQ(busy.ReadEnd(), net::error::eof);  // Connection: close after it
  server->Wait();
  const auto waited = std::chrono::steady_clock::now();
  EXPECT_LT(waited - answered_at, 2s);
  EXPECT_LT(waited - stop_at, o.shutdown_grace);
}

TEST_F(LiveServer, WsIngestStreamsFramesAndKeepsWhatIsValid) {
  const std::string store = CopyStore("store-wsingest");
  const auto tokens = MakeTokens("wsi.json", ReadAccess::kOpen);
  ServerOptions o;
  o.store_dir = store;
  o.auth_file = AuthPath("wsi.json");
  auto server = Start(o);
  ASSERT_TRUE(server);
  const uint16_t port = server->port();
  beast::error_code ec;
  {  // a read token may not ingest
    WsClient ws(port);
    ws.Handshake("/ingest", "strata.v1, bearer." + tokens.second, ec);
    EXPECT_TRUE(ec);
  }
  WsClient sub(port);
  sub.Handshake("/ws", "strata.v1", ec);
  ASSERT_FALSE(ec) << ec.message();
  WsClient ws(port, 60s);
  ws.Handshake("/ingest", "strata.v1, bearer." + tokens.first, ec);
  ASSERT_FALSE(ec) << ec.message();
  // The log's frames, one per binary message (DESIGN.md section 4), and one bad frame
  // in the middle.
  const std::string log = ReadFile(SecondLog());
  size_t pos = ingest::kLogPreambleBytes, frames = 0;
  ws.stream().binary(true);
  while (pos + ingest::kFrameHeaderBytes <= log.size()) {
    const uint32_t n = ingest::LoadLe32(reinterpret_cast<const uint8_t*>(log.data() + pos));
    const size_t size = ingest::kFrameHeaderBytes + n;
    ASSERT_LE(pos + size, log.size());
    ws.stream().write(net::buffer(log.data() + pos, size));
    if (++frames == 50) ws.stream().write(net::buffer(std::string("\x05\0\0\0junkjunkjunk", 17)));
    pos += size;
  }
  ws.Send(R"({"type":"end"})");
  const json refused = ws.Receive();
  EXPECT_EQ(refused["type"], "error") << refused;
  json done = ws.Receive();
  ASSERT_EQ(done["type"], "ingested") << done;
  EXPECT_EQ(done["records"], frames - 1);  // all but the header
  EXPECT_EQ(done["refused"], 1);
  ASSERT_EQ(done["versions"].size(), 1u) << done;
  EXPECT_EQ(done["versions"][0], versions_ + 1);
  EXPECT_EQ(ws.ReceiveError(), websocket::error::closed);
  // Subscribers heard of it: the version, or, where the subscriber (which read nothing
  // while the log streamed) fell more than its queue behind on poses, a resync to it
  // (DESIGN.md section 8). An earlier resync, to the version before, may come first.
  json m = sub.Receive();
  while (m["type"] == "pose" || (m["type"] == "resync" && m["version"] < versions_ + 1))
    m = sub.Receive();
  if (m["type"] == "resync") {
    EXPECT_EQ(m["version"], versions_ + 1) << m;
  } else {
    EXPECT_EQ(m["type"], "version") << m;
    EXPECT_EQ(m["id"], versions_ + 1);
  }
}

}  // namespace
}  // namespace strata::server::live
