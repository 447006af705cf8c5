// Bad input campaign, server side (tests/BAD_INPUTS.md), continued: bad tokens on HTTP and
// WebSocket routes, and a /ws subscriber that never reads while many versions are pushed.
#include <sys/socket.h>

#include "bad_input_server.h"

namespace strata::server::live {
namespace {

http::request<http::string_body> Ingest(const std::string& authorization) {
  Headers h = {{"Content-Type", "application/octet-stream"}};
  if (!authorization.empty()) h.emplace_back("Authorization", authorization);
  return Request(http::verb::post, "/api/v1/ingest", h, "not a log");
}

TEST_F(BadInput, BadTokensAre401Or403WithJsonErrorsAndNeverEchoed) {
  const auto [ingest_token, read_token] = MakeTokens("bad-tokens.json", ReadAccess::kToken);
  ServerOptions o;
  o.auth_file = (root_ / "bad-tokens.json").string();
  auto server = Start(o);
  ASSERT_TRUE(server);
  const uint16_t port = server->port();
  const std::vector<std::string> bad = {
      "",                                        // none
      "Bearer",                                  // no token
      "Bearer ",                                 // empty
      "Bearer    ",                              // blanks
      "Basic YXN2LTE6c2VjcmV0",                  // another scheme
      "Token " + ingest_token,                   // another scheme, a good token
      "Bearer" + ingest_token,                   // no space
      "Bearer not-a-token",                      // unknown
      "Bearer " + ingest_token + "x",            // a near miss
      "Bearer " + ingest_token.substr(1),        // a near miss
      "Bearer " + ingest_token + " extra",       // two words
      "Bearer " + ingest_token + ",",            // not token68
      "Bearer tok\"en",                          // not token68
      "Bearer " + std::string(300, 'A'),         // over kMaxTokenBytes
      "Bearer " + std::string(8000, 'A') + "=",  // long
  };
  for (const std::string& a : bad) {
    Client c(port);
    const Response ingest = c.Send(Ingest(a));
    EXPECT_EQ(ingest.result_int(), 401) << a.substr(0, 40) << " " << ingest.body();
    EXPECT_EQ(ErrorOf(ingest)["code"], "unauthorized") << a.substr(0, 40);
    EXPECT_EQ(ingest[http::field::www_authenticate], "Bearer realm=\"strata\"");
    const Headers h = a.empty() ? Headers{} : Headers{{"Authorization", a}};
    Client reader(port);  // the refused ingest closed its connection
    const Response read = reader.Get("/api/v1/site", h);
    EXPECT_EQ(read.result_int(), 401) << a.substr(0, 40) << " " << read.body();
    ErrorOf(read);
    for (const Response* r : {&ingest, &read}) {
      EXPECT_EQ(r->body().find(ingest_token.substr(1, 20)), std::string::npos) << r->body();
      EXPECT_EQ(r->body().find("AAAAAAAA"), std::string::npos) << r->body();
    }
  }
  {  // A read token on ingest: 403, naming the token's name but not the token.
    Client c(port);
    const Response r = c.Send(Ingest("Bearer " + read_token));
    EXPECT_EQ(r.result_int(), 403) << r.body();
    const json e = ErrorOf(r);
    EXPECT_NE(e.value("message", "").find("viewer"), std::string::npos) << r.body();
    EXPECT_EQ(r.body().find(read_token), std::string::npos);
  }
  // The WebSocket routes: WS /ingest with a read token is 403, unknown or empty tokens and
  // tickets 401, a bearer subprotocol without strata.v1 400; all JSON errors.
  const std::vector<std::tuple<std::string, std::string, int>> ws = {
      {"/ingest", "strata.v1, bearer." + read_token, 403},
      {"/ingest", "strata.v1, bearer.wrong", 401},
      {"/ingest", "strata.v1", 401},
      {"/ws", "strata.v1, bearer.", 400},
      {"/ws", "strata.v1, bearer." + ingest_token + "x", 401},
      {"/ws?ticket=", "strata.v1", 401},
      {"/ws?ticket=" + std::string(64, 'a'), "strata.v1", 401},
      {"/ws?token=" + read_token, "strata.v1", 401},  // never a token in a query
      {"/ws", "bearer." + read_token, 400},
  };
  for (const auto& [target, protocols, status] : ws) {
    const Response r = RawUpgrade(port, target, protocols);
    EXPECT_EQ(r.result_int(), status) << target << " " << protocols << " " << r.body();
    ErrorOf(r);
    EXPECT_EQ(r.body().find(read_token), std::string::npos);
  }
  // The right tokens still work after all that.
  Client c(port);
  EXPECT_EQ(c.Get("/api/v1/site", {{"Authorization", "Bearer " + read_token}}).result_int(), 200);
}

TEST_F(BadInput, WsSubscriberThatNeverReadsCollapsesToAResync) {
  // A store of its own, empty: the versions come from another writer while we watch.
  const std::string store = (root_ / "flood").string();
  fs::remove_all(store);
  ASSERT_TRUE(mapping::CreateSqliteStore(store, Site()).ok());
  ServerOptions o;
  o.store_dir = store;
  o.ws_queue_messages = 8;
  auto server = Start(o);
  ASSERT_TRUE(server);
  const uint16_t port = server->port();
  SlowWs slow(port, 4096);
  WsClient good(port, 60s);
  beast::error_code ec;
  good.Handshake("/ws", "strata.v1", ec);
  ASSERT_FALSE(ec) << ec.message();
  auto send = [](websocket::stream<tcp::socket>& ws, const std::string& text) {
    ws.text(true);
    ws.write(net::buffer(text));
  };
  for (auto* ws : {&slow.stream(), &good.stream()}) {
    send(*ws, R"({"type":"subscribe","layers":["dem"]})");
    send(*ws, R"({"type":"ping"})");
    beast::flat_buffer b;
    ws->read(b);  // the pong: the session has joined and has the subscription
    ASSERT_EQ(json::parse(beast::buffers_to_string(b.data()))["type"], "pong");
  }
  // 90 versions of 3,000 tiles: ~5.4 MB of version messages per subscriber, more than the
  // ~3 MB that loopback TCP buffers for a reader that does not read.
  constexpr int kVersions = 90, kTiles = 3000;
  std::thread writer(CommitVersions, store, kVersions, kTiles);
  struct Join {
    std::thread& t;
    ~Join() { t.join(); }
  } join{writer};
  // The reading subscriber gets every version, in order, whole.
  for (int64_t id = 1; id <= kVersions; ++id) {
    const json m = good.Receive();
    ASSERT_EQ(m["type"], "version") << m.dump().substr(0, 200);
    ASSERT_EQ(m["id"], id);
    ASSERT_EQ(m["changed"]["dem"].size(), size_t{kTiles});
  }
  // The other one's queue collapsed: the server counted resyncs instead of queueing.
  Client c(port);
  const std::string metrics = c.Get("/metrics").body();
  const std::string counter = "strata_ws_messages_total{type=\"resync\"} ";
  const auto at = metrics.find(counter);
  ASSERT_NE(at, std::string::npos) << metrics;
  EXPECT_GE(std::stoll(metrics.substr(at + counter.size())), 1) << metrics.substr(at, 60);
  // Now it reads: fewer messages than versions (what the kernel buffered, then resyncs and
  // what came after), in order, ending at the latest.
  int messages = 0, resyncs = 0;
  int64_t last = 0;
  while (last < kVersions) {
    beast::flat_buffer b;
    slow.stream().read(b);
    const json m = json::parse(beast::buffers_to_string(b.data()));
    ++messages;
    const bool resync = m["type"] == "resync";
    ASSERT_TRUE(resync || m["type"] == "version") << m.dump().substr(0, 200);
    const int64_t id = resync ? m["version"].get<int64_t>() : m["id"].get<int64_t>();
    EXPECT_GE(id, last);
    last = id;
    resyncs += resync;
  }
  std::printf("slow subscriber: %d messages (%d resyncs) for %d versions\n", messages, resyncs,
              kVersions);
  EXPECT_GE(resyncs, 1);
  EXPECT_LT(messages, kVersions) << resyncs << " resyncs";
  EXPECT_EQ(json::parse(c.Get("/healthz").body())["latest_version"], kVersions);
}

}  // namespace
}  // namespace strata::server::live
