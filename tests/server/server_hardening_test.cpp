// The adversarial probe's findings (issue 36; tests/BAD_INPUTS.md, "Server: the probe"),
// each against the real server over 127.0.0.1: the request is classified by the route it
// dispatches to, framing the specification forbids is refused, and errors stay short.
#include <fstream>
#include <regex>
#include <thread>

#include "bad_input_server.h"

namespace strata::server::live {
namespace {

/// The value of an unlabelled series in a /metrics text.
int64_t Series(const std::string& text, const std::string& name) {
  std::smatch m;
  if (!std::regex_search(text, m, std::regex("\n" + name + " ([0-9]+)"))) return -1;
  return std::stoll(m[1]);
}

TEST_F(BadInput, PercentEncodedSlowRoutesRunOnThePool) {
  auto server = Start();
  ASSERT_TRUE(server);
  Client c(server->port());
  const int64_t before = Series(c.Get("/metrics").body(), "strata_slow_requests_total");
  ASSERT_GE(before, 0);
  // Routing decodes the path; the choice of thread follows the same decoded route (it
  // read the raw prefix before: these three ran on the I/O threads, past the cap).
  const std::vector<std::string> slow = {"/api/v1/%76erify", "/api/v1/d%69ff?from=1&to=1",
                                         "/tiles/%64iff/0/0/0.png?from=1&to=1", "/api/v1/verify"};
  for (const auto& t : slow) {
    const Response r = c.Get(t);
    EXPECT_LT(r.result_int(), 500) << t << ": " << r.body();
  }
  EXPECT_EQ(Series(c.Get("/metrics").body(), "strata_slow_requests_total"),
            before + static_cast<int64_t>(slow.size()));
  // A fast route, encoded, is not sent there.
  EXPECT_EQ(c.Get("/%68ealthz").result_int(), 200);
  EXPECT_EQ(Series(c.Get("/metrics").body(), "strata_slow_requests_total"),
            before + static_cast<int64_t>(slow.size()));
  // On a server whose reads need a token, an anonymous slow request is refused on its
  // connection's loop: it takes no slot of the pool.
  ServerOptions o;
  const auto tokens = MakeTokens("slow-routes.json", ReadAccess::kToken);
  o.auth_file = (root_ / "slow-routes.json").string();
  auto guarded = Start(o);
  ASSERT_TRUE(guarded);
  Client anon(guarded->port());
  EXPECT_EQ(anon.Get("/api/v1/%76erify").result_int(), 401);
  const std::string m = anon.Get("/metrics", {{"Authorization", "Bearer " + tokens.second}}).body();
  EXPECT_EQ(Series(m, "strata_slow_requests_total"), 0) << m.substr(0, 200);
  EXPECT_EQ(anon.Get("/api/v1/verify", {{"Authorization", "Bearer " + tokens.second}}).result_int(),
            200);
}

TEST_F(BadInput, ErrorsNeverEchoALongMethodWhole) {
  auto server = Start();
  ASSERT_TRUE(server);
  for (const char* target : {"/healthz", "/no/such/route"}) {
    Client c(server->port());
    c.WriteRaw(std::string(15000, 'M') + " " + target + " HTTP/1.1\r\nHost: x\r\n\r\n");
    const Response r = c.Read();
    EXPECT_TRUE(r.result_int() == 405 || r.result_int() == 404) << r.result_int();
    EXPECT_LT(r.body().size(), 400u) << r.body().substr(0, 300);
    ErrorOf(r);
  }
}

/// The answer to raw request bytes on a new connection, and whether the server then
/// closed it (nothing more is read from it, so a body can never become a request).
std::pair<Response, bool> RawExchange(uint16_t port, const std::string& bytes) {
  Client c(port);
  c.WriteRaw(bytes);
  Response r = c.Read();
  return {r, c.ReadEnd() == net::error::eof};
}

TEST_F(BadInput, TransferEncodingsOtherThanAFinalChunkedAreRefusedAndTheConnectionClosed) {
  auto server = Start();
  ASSERT_TRUE(server);
  // The body is a whole request: read as one (the probe's finding), it would be answered.
  const std::string smuggled = "GET /api/v1/verify HTTP/1.1\r\nHost: x\r\n\r\n";
  for (const char* te : {"xchunked", "chunked, identity", "identity", "chunked, chunked"}) {
    const auto [r, closed] = RawExchange(
        server->port(),
        std::string("POST /api/v1/ws-ticket HTTP/1.1\r\nHost: x\r\nTransfer-Encoding: ") + te +
            "\r\n\r\n" + smuggled);
    EXPECT_EQ(r.result_int(), 400) << te << ": " << r.body();
    EXPECT_FALSE(r.keep_alive()) << te;
    EXPECT_TRUE(closed) << te << ": the connection stayed open";
    ErrorOf(r);
  }
  {  // A coding this server does not implement, before a final chunked: 501.
    const auto [r, closed] = RawExchange(server->port(),
                                         "POST /api/v1/ws-ticket HTTP/1.1\r\nHost: "
                                         "x\r\nTransfer-Encoding: gzip, chunked\r\n\r\n0\r\n\r\n");
    EXPECT_EQ(r.result_int(), 501) << r.body();
    EXPECT_TRUE(closed);
  }
  {  // Transfer-Encoding in HTTP/1.0: faulty framing.
    const auto [r, closed] = RawExchange(
        server->port(), "GET /healthz HTTP/1.0\r\nTransfer-Encoding: chunked\r\n\r\n0\r\n\r\n");
    EXPECT_EQ(r.result_int(), 400) << r.body();
    EXPECT_TRUE(closed);
  }
  {  // A malformed chunk size: 400 with a JSON error, not a silent close.
    const auto [r, closed] =
        RawExchange(server->port(),
                    "POST /api/v1/ws-ticket HTTP/1.1\r\nHost: x\r\nTransfer-Encoding: "
                    "chunked\r\n\r\nzz\r\nab\r\n0\r\n\r\n");
    EXPECT_EQ(r.result_int(), 400) << r.body();
    EXPECT_NE(ErrorOf(r)["message"].get<std::string>().find("malformed body"), std::string::npos);
    EXPECT_TRUE(closed);
  }
  // chunked alone (any case, empty list elements ignored) is read as it should be.
  for (const char* te : {"Chunked", "chunked, ", ", chunked"}) {
    Client ok(server->port());
    ok.WriteRaw(std::string("GET /healthz HTTP/1.1\r\nHost: x\r\nTransfer-Encoding: ") + te +
                "\r\n\r\n0\r\n\r\n");
    EXPECT_EQ(ok.Read().result_int(), 200) << te;
    EXPECT_EQ(ok.Get("/healthz").result_int(), 200) << te;  // and the connection kept
  }
}

TEST_F(BadInput, AnHttp11RequestNeedsExactlyOneHost) {
  auto server = Start();
  ASSERT_TRUE(server);
  for (const std::string& head : std::vector<std::string>{
           "GET /healthz HTTP/1.1\r\n", "GET /healthz HTTP/1.1\r\nHost: a\r\nHost: b\r\n",
           "GET /healthz HTTP/1.0\r\nHost: a\r\nHost: a\r\n"}) {
    const auto [r, closed] = RawExchange(server->port(), head + "\r\n");
    EXPECT_EQ(r.result_int(), 400) << head;
    EXPECT_NE(ErrorOf(r)["message"].get<std::string>().find("Host"), std::string::npos);
    EXPECT_TRUE(closed);
  }
  // HTTP/1.0 may leave Host out.
  EXPECT_EQ(RawExchange(server->port(), "GET /healthz HTTP/1.0\r\n\r\n").first.result_int(), 200);
}

TEST_F(BadInput, TileJsonNeverAdvertisesAHostTheServerWasNotGiven) {
  ServerOptions o;
  o.allowed_hosts = {"Maps.Example.org:8443"};
  auto server = Start(o);
  ASSERT_TRUE(server);
  Client c(server->port());
  const std::string port = std::to_string(server->port());
  auto tiles_url = [&](const std::string& host) {
    const Response r = c.Get("/tiles/dem.json", {{"Host", host}});
    return json::parse(r.body()).at("tiles").at(0).get<std::string>();
  };
  const std::string bound = "http://127.0.0.1:" + port + "/tiles/dem/";
  EXPECT_EQ(tiles_url("attacker.example").rfind(bound, 0), 0u) << tiles_url("attacker.example");
  EXPECT_EQ(tiles_url("localhost:" + port).rfind("http://localhost:" + port + "/", 0), 0u);
  EXPECT_EQ(tiles_url("maps.example.org:8443").rfind("http://maps.example.org:8443/", 0), 0u);
}

TEST_F(BadInput, StaticFilesFollowNoSymlinkOutOfTheWebDir) {
  const fs::path web = root_ / "symlinks" / "web", outside = root_ / "symlinks" / "secret.txt";
  fs::create_directories(web / "assets");
  std::ofstream(outside) << "secret";
  std::ofstream(web / "assets" / "app.js") << "app";
  fs::create_symlink(outside, web / "leak.txt");
  fs::create_directory_symlink(outside.parent_path(), web / "up");
  fs::create_symlink(web / "assets" / "app.js", web / "latest.js");  // inside: served
  ServerOptions o;
  o.web_dir = web.string();
  auto server = Start(o);
  ASSERT_TRUE(server);
  Client c(server->port());
  for (const char* t : {"/leak.txt", "/up/secret.txt"}) {
    const Response r = c.Get(t);
    EXPECT_EQ(r.result_int(), 404) << t;
    EXPECT_EQ(r.body().find("secret"), std::string::npos) << t;
  }
  const Response ok = c.Get("/latest.js");
  EXPECT_EQ(ok.result_int(), 200);
  EXPECT_EQ(ok.body(), "app");
}

/// A WS /ingest connection with the fixture's ingest token.
std::unique_ptr<WsClient> IngestStream(uint16_t port, const std::string& token) {
  auto ws = std::make_unique<WsClient>(port, 60s);
  beast::error_code ec;
  ws->Handshake("/ingest", "strata.v1, bearer." + token, ec);
  EXPECT_FALSE(ec) << ec.message();
  return ws;
}

TEST_F(BadInput, AJsonBombOnWsIngestIsRefusedUnparsed) {
  ServerOptions o;
  const auto tokens = MakeTokens("bomb.json", ReadAccess::kOpen);
  o.auth_file = (root_ / "bomb.json").string();
  auto server = Start(o);
  ASSERT_TRUE(server);
  auto ws = IngestStream(server->port(), tokens.first);
  // 8 MiB of '[' (the probe's 63 MiB peaked at 5 GB and held an I/O thread for 14 s).
  ws->Send(std::string(8 << 20, '['));
  const json reply = ws->Receive();
  EXPECT_EQ(reply["type"], "error");
  EXPECT_NE(reply["message"].get<std::string>().find("at most 256 bytes"), std::string::npos)
      << reply.dump();
  Client c(server->port());
  EXPECT_EQ(c.Get("/healthz").result_int(), 200);
  // Refused as soon as it passes the limit, before its end arrives: a text message is
  // never buffered whole (it was, up to the 64 MiB frame limit, before it was refused).
  ws->stream().text(true);
  ws->stream().write_some(false, net::buffer(std::string(4096, '[')));  // more to come
  const json early = ws->Receive();
  EXPECT_EQ(early["type"], "error");
  EXPECT_NE(early["message"].get<std::string>().find("at most 256 bytes"), std::string::npos);
  ws->stream().write_some(true, net::buffer(std::string(4096, '[')));  // its end, passed over
  ws->Send(R"({"type":"end"})");  // still served: the end of a stream with no header
  EXPECT_NE(ws->Receive()["message"].get<std::string>().find("no log header"), std::string::npos);
}

TEST_F(BadInput, AWsIngestClientThatNeverReadsItsErrorsIsClosed) {
  ServerOptions o;
  const auto tokens = MakeTokens("noread.json", ReadAccess::kOpen);
  o.auth_file = (root_ / "noread.json").string();
  o.socket_send_buffer_bytes = 4096;
  auto server = Start(o);
  ASSERT_TRUE(server);
  auto ws = IngestStream(server->port(), tokens.first);
  // Bad frames, never reading the error each one gets: the replies fill the socket, then
  // at most 64 queue, then the server closes the connection (it queued 1.5 GB before).
  ws->stream().binary(true);
  const std::string bad(8, '\xff');
  beast::error_code ec;
  int sent = 0;
  for (; sent < 500'000 && !ec; ++sent) ws->stream().write(net::buffer(bad), ec);
  EXPECT_TRUE(ec) << "the server never closed a connection that does not read";
  EXPECT_LT(sent, 500'000);
  Client c(server->port());
  EXPECT_EQ(c.Get("/healthz").result_int(), 200);
}

TEST_F(BadInput, ASubscriberThatReadsNothingIsDroppedOnceItsQueueIsFull) {
  const std::string store = (root_ / "stall").string();
  fs::remove_all(store);
  ASSERT_TRUE(mapping::CreateSqliteStore(store, Site()).ok());
  ServerOptions o;
  o.store_dir = store;
  o.ws_queue_messages = 8;
  o.ws_stall_timeout = 0ms;  // dropped as soon as its queue is full behind a write
  o.socket_send_buffer_bytes = 8192;
  auto server = Start(o);
  ASSERT_TRUE(server);
  SlowWs slow(server->port(), 4096);
  slow.stream().text(true);
  slow.stream().write(net::buffer(std::string(R"({"type":"ping"})")));
  beast::flat_buffer b;
  slow.stream().read(b);            // the pong: it has joined
  CommitVersions(store, 40, 3000);  // ~2.4 MB of version messages
  Client c(server->port());
  const auto dropped = [&] {
    const std::string m = c.Get("/metrics").body();
    return m.find("strata_ws_messages_total{type=\"dropped\"} 1") != std::string::npos;
  };
  const auto deadline = std::chrono::steady_clock::now() + 60s;
  while (!dropped() && std::chrono::steady_clock::now() < deadline)
    std::this_thread::sleep_for(10ms);
  EXPECT_TRUE(dropped()) << c.Get("/metrics").body();
  // What the kernel had buffered, then the end of the connection.
  beast::error_code ec;
  for (int i = 0; i < 100 && !ec; ++i) {
    b.clear();
    slow.stream().read(b, ec);
  }
  EXPECT_TRUE(ec);
}

TEST_F(BadInput, IngestAnswersNameTheUploadersLogNotTheServersPaths) {
  const std::string store = (root_ / "answers").string();
  fs::remove_all(store);
  fs::copy(Store(), store, fs::copy_options::recursive);
  const auto tokens = MakeTokens("answers.json", ReadAccess::kOpen);
  ServerOptions o;
  o.store_dir = store;
  o.auth_file = (root_ / "answers.json").string();
  auto server = Start(o);
  ASSERT_TRUE(server);
  Client c(server->port());
  const Headers auth = {{"Authorization", "Bearer " + tokens.first}};
  const Response r = c.Send(Request(http::verb::post, "/api/v1/ingest?name=asv-2026-12-22.slog",
                                    auth, std::string(5000, 'x')));
  EXPECT_EQ(r.result_int(), 422) << r.body();
  const std::string message = ErrorOf(r)["message"].get<std::string>();
  EXPECT_NE(message.find("asv-2026-12-22.slog"), std::string::npos) << message;
  for (const std::string& secret :
       {std::string("incoming"), std::string("post-"), std::to_string(::getpid()), store})
    EXPECT_EQ(message.find(secret), std::string::npos) << secret << " in: " << message;
  // A name that is no file name is refused before the body is read.
  Client bad(server->port());
  EXPECT_EQ(
      bad.Send(Request(http::verb::post, "/api/v1/ingest?name=..%2Fetc", auth, "x")).result_int(),
      400);
  // A store where nothing can be staged: 503, ingest unavailable, no path named.
  fs::remove_all(fs::path(store) / "incoming");
  std::ofstream(fs::path(store) / "incoming") << "not a directory";
  Client ro(server->port());
  const Response u = ro.Send(Request(http::verb::post, "/api/v1/ingest", auth, "x"));
  EXPECT_EQ(u.result_int(), 503) << u.body();
  EXPECT_NE(ErrorOf(u)["message"].get<std::string>().find("ingest is unavailable"),
            std::string::npos);
  EXPECT_EQ(u.body().find(store), std::string::npos) << u.body();
}

TEST_F(BadInput, AnUploadOnASlowLinkIsCutOnlyWhenItStops) {
  const auto tokens = MakeTokens("slow.json", ReadAccess::kOpen);
  ServerOptions o;
  o.auth_file = (root_ / "slow.json").string();
  o.read_timeout = 1000ms;
  auto server = Start(o);
  ASSERT_TRUE(server);
  // 300 kB over about 2.3 s, a piece every 150 ms: more than twice the read timeout in
  // all, never that long without progress. (It was closed at the timeout, unanswered.)
  constexpr int kPieces = 15, kPiece = 20'000;
  Client c(server->port());
  c.WriteRaw("POST /api/v1/ingest?name=slow.slog HTTP/1.1\r\nHost: x\r\nAuthorization: Bearer " +
             tokens.first + "\r\nContent-Length: " + std::to_string(kPieces * kPiece) + "\r\n\r\n");
  for (int i = 0; i < kPieces; ++i) {
    std::this_thread::sleep_for(150ms);
    c.WriteRaw(std::string(kPiece, 'x'));
  }
  beast::error_code ec;
  const Response r = c.Read(&ec);
  ASSERT_FALSE(ec) << "the upload was cut: " << ec.message();
  EXPECT_EQ(r.result_int(), 422) << r.body();  // the whole body arrived: not a log
  // One that stops: closed at the timeout, and nothing staged is left.
  Client stalled(server->port());
  stalled.WriteRaw("POST /api/v1/ingest HTTP/1.1\r\nHost: x\r\nAuthorization: Bearer " +
                   tokens.first + "\r\nContent-Length: 100000\r\n\r\n" + std::string(5000, 'x'));
  EXPECT_EQ(stalled.ReadEnd(), net::error::eof);
  std::this_thread::sleep_for(100ms);
  const fs::path incoming = fs::path(Store()) / "incoming";
  size_t staged = 0;
  if (fs::exists(incoming))
    for ([[maybe_unused]] const auto& e : fs::directory_iterator(incoming)) ++staged;
  EXPECT_EQ(staged, 0u);
}

}  // namespace
}  // namespace strata::server::live
