// Bad input campaign, server side (tests/BAD_INPUTS.md): the real server over 127.0.0.1
// fed huge headers and bodies, a slowloris client, 10,000 pipelined requests, path
// traversal and bad tile coordinates. Tokens and the WebSocket: server_bad_input_ws_test.cpp.
#include <sys/socket.h>

#include <atomic>
#include <sstream>

#include "bad_input_server.h"

namespace strata::server::live {
namespace {

/// A GET written as raw bytes (no client-side normalization), answered on a new connection.
Response RawGet(uint16_t port, const std::string& target, const std::string& headers = "") {
  Client c(port);
  c.WriteRaw("GET " + target + " HTTP/1.1\r\nHost: x\r\n" + headers + "\r\n");
  return c.Read();
}

TEST_F(BadInput, HugeHeadersAndTargetsAreRefusedWithTheirStatus) {
  auto server = Start();  // the default limits: 16 KiB of header
  ASSERT_TRUE(server);
  const uint16_t port = server->port();
  {  // Many small header fields, 20 KiB in all: 431, and the connection is closed.
    std::string fields;
    for (int i = 0; i < 1000; ++i) fields += "X-F" + std::to_string(i) + ": " + "0123456789\r\n";
    Client c(port);
    c.WriteRaw("GET /healthz HTTP/1.1\r\nHost: x\r\n" + fields + "\r\n");
    const Response r = c.Read();
    EXPECT_EQ(r.result_int(), 431) << r.body();
    EXPECT_EQ(ErrorOf(r)["code"], "header too large");
    EXPECT_FALSE(r.keep_alive());
    EXPECT_EQ(c.ReadEnd(), net::error::eof);
  }
  {  // One 1 MiB header line: 431 at the limit, without waiting for the rest.
    Client c(port);
    c.WriteRaw("GET /healthz HTTP/1.1\r\nHost: x\r\nX-Pad: " + std::string(32 * 1024, 'a'));
    const Response r = c.Read();
    EXPECT_EQ(r.result_int(), 431) << r.body();
  }
  // A request-target over 4096 bytes (but inside the header limit): 400 naming the rule.
  const Response long_target = RawGet(port, "/tiles/" + std::string(5000, 'a'));
  EXPECT_EQ(long_target.result_int(), 400) << long_target.body();
  EXPECT_NE(ErrorOf(long_target)["message"].get<std::string>().find("longer than 4096"),
            std::string::npos);
  // A target over the header limit: 431.
  EXPECT_EQ(RawGet(port, "/" + std::string(20000, 'a')).result_int(), 431);
  EXPECT_EQ(RawGet(port, "/healthz").result_int(), 200);
}

TEST_F(BadInput, HugeBodiesAreRefusedFromTheirLength) {
  auto server = Start();  // 64 KiB for any body but an ingest
  ASSERT_TRUE(server);
  const uint16_t port = server->port();
  {  // A 1 GiB Content-Length on a GET: 413 at once, from the header, no body sent.
    Client c(port, 5s);
    c.WriteRaw("GET /healthz HTTP/1.1\r\nHost: x\r\nContent-Length: 1073741824\r\n\r\n");
    const Response r = c.Read();
    EXPECT_EQ(r.result_int(), 413) << r.body();
    EXPECT_EQ(ErrorOf(r)["code"], "payload too large");
    EXPECT_FALSE(r.keep_alive());
  }
  {  // A chunked body that grows past the limit: 413 once it does.
    Client c(port, 5s);
    std::string chunks;
    for (int i = 0; i < 80; ++i) chunks += "400\r\n" + std::string(1024, 'x') + "\r\n";
    c.WriteRaw("GET /healthz HTTP/1.1\r\nHost: x\r\nTransfer-Encoding: chunked\r\n\r\n" + chunks);
    const Response r = c.Read();
    EXPECT_EQ(r.result_int(), 413) << r.body();
  }
  // A Content-Length that overflows 64 bits, or two that disagree: 400.
  const Response overflow = RawGet(port, "/healthz", "Content-Length: 99999999999999999999\r\n");
  EXPECT_EQ(overflow.result_int(), 400) << overflow.body();
  ErrorOf(overflow);
  EXPECT_EQ(RawGet(port, "/healthz", "Content-Length: 1\r\nContent-Length: 2\r\n").result_int(),
            400);
}

TEST_F(BadInput, SlowlorisIsClosedAtTheReadTimeoutWhileOthersAreServed) {
  ServerOptions o;
  o.read_timeout = 1500ms;
  o.idle_timeout = 1500ms;
  auto server = Start(o);
  ASSERT_TRUE(server);
  const uint16_t port = server->port();
  // Two slow clients, one header byte a second: a new connection (read_timeout), and one
  // that sent a whole request first (the next header gets idle_timeout).
  // t0 before they connect: the server's timers for both start after it.
  const auto t0 = std::chrono::steady_clock::now();
  Client fresh(port), kept(port);
  ASSERT_EQ(kept.Get("/healthz").result_int(), 200);
  std::atomic<bool> stop{false};
  auto trickle = [&stop](Client& c) {
    const std::string req = "GET /healthz HTTP/1.1\r\nHost: x\r\n\r\n";
    for (size_t i = 0; i < req.size() && !stop; ++i) {
      try {
        c.WriteRaw(req.substr(i, 1));
      } catch (const std::exception&) {
        return;  // closed by the server
      }
      for (int k = 0; k < 10 && !stop; ++k) std::this_thread::sleep_for(100ms);
    }
  };
  std::thread a(trickle, std::ref(fresh)), b(trickle, std::ref(kept));
  // Meanwhile another client is served normally, several times.
  Client other(port);
  for (int i = 0; i < 5; ++i) {
    EXPECT_EQ(other.Get("/healthz").result_int(), 200) << i;
    std::this_thread::sleep_for(200ms);
  }
  for (Client* c : {&fresh, &kept}) {
    const beast::error_code end = c->ReadEnd();  // no response: closed
    const double s = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
    EXPECT_TRUE(end == net::error::eof || end == net::error::connection_reset) << end.message();
    EXPECT_GE(s, 1.4);
    EXPECT_LT(s, 10.0);  // trickling the whole request would take 37 s
  }
  stop = true;
  a.join();
  b.join();
  EXPECT_EQ(other.Get("/healthz").result_int(), 200);
}

TEST_F(BadInput, TenThousandPipelinedRequestsAnsweredInOrder) {
  auto server = Start();
  ASSERT_TRUE(server);
  Client c(server->port(), 60s);
  const TileId centre = Centre(c);
  // A 404 that names its path (so the order is checked), a tile, health, a 400.
  auto target = [&](int i) {
    switch (i % 4) {
      case 0:
        return "/nothing/" + std::to_string(i);
      case 1:
        return "/tiles/dem/" + centre.ToString() + ".png?v=1";
      case 2:
        return std::string("/healthz");
      default:
        return "/tiles/dem/" + std::to_string(i) + "/0/0.png";  // z > 30 from i = 31
    }
  };
  constexpr int kRequests = 10000;
  std::string all;
  for (int i = 0; i < kRequests; ++i) {
    std::ostringstream req;
    req << Request(http::verb::get, target(i));
    all += req.str();
  }
  // Written by a second thread while this one reads: the server answers one request at a
  // time and reads on only as the answers are taken, so neither side buffers them all.
  std::thread writer([&] {
    try {
      c.WriteRaw(all);
    } catch (const std::exception&) {  // the watchdog cut a stuck connection: reads fail
    }
  });
  struct Join {
    std::thread& t;
    ~Join() { t.join(); }
  } join{writer};
  std::string etag;
  int answered = 0;
  for (int i = 0; i < kRequests; ++i) {
    beast::error_code ec;
    const Response r = c.Read(&ec);
    ASSERT_FALSE(ec) << i << ": " << ec.message();
    ++answered;
    ASSERT_TRUE(r.keep_alive()) << i;
    switch (i % 4) {
      case 0:
        ASSERT_EQ(r.result_int(), 404) << i;
        ASSERT_NE(r.body().find("/nothing/" + std::to_string(i) + "\""), std::string::npos)
            << i << " " << r.body();
        break;
      case 1:
        ASSERT_EQ(r.result_int(), 200) << i;
        if (etag.empty()) etag = std::string(r[http::field::etag]);
        ASSERT_EQ(r[http::field::etag], etag) << i;
        break;
      case 2:
        ASSERT_EQ(r.result_int(), 200) << i;
        ASSERT_EQ(json::parse(r.body())["status"], "ok") << i;
        break;
      default:
        ASSERT_EQ(r.result_int(), i <= 30 ? 204 : 400) << i << " " << r.body();
    }
  }
  EXPECT_EQ(answered, kRequests);
  EXPECT_EQ(c.Get("/healthz").result_int(), 200);  // and the connection is still usable
}

TEST_F(BadInput, PathTraversalNeverLeavesTheWebDir) {
  const fs::path web = root_ / "traversal" / "web";
  fs::create_directories(web / "sub");
  std::ofstream(web / "index.html") << "<html>app</html>";
  std::ofstream(web / "sub" / "a.txt") << "inside";
  std::ofstream(root_ / "traversal" / "secret.txt") << "TOP-SECRET";
  std::ofstream(root_ / "secret.txt") << "TOP-SECRET";
  ServerOptions o;
  o.web_dir = web.string();
  auto server = Start(o);
  ASSERT_TRUE(server);
  const uint16_t port = server->port();
  EXPECT_EQ(RawGet(port, "/").body(), "<html>app</html>");
  EXPECT_EQ(RawGet(port, "/sub/a.txt").body(), "inside");
  const std::vector<std::pair<std::string, int>> cases = {
      {"/../secret.txt", 400},
      {"/sub/../../secret.txt", 400},
      {"/%2e%2e/secret.txt", 400},
      {"/%2E%2E/secret.txt", 400},
      {"/.%2e/secret.txt", 400},
      {"/sub/..%2f..%2fsecret.txt", 400},
      {"/%2e%2e%2fsecret.txt", 400},
      {"/%2e%2e%2f%2e%2e%2fsecret.txt", 400},
      {"/sub%2f..%2f..%2fsecret.txt", 400},
      {"/%c0%ae%c0%ae/secret.txt", 400},  // overlong UTF-8 dots
      {"/index.html%00", 400},
      {"/secret.txt%00.html", 400},
      {"/..\\secret.txt", 400},
      {"/%5c..%5csecret.txt", 400},
      {"/sub%5c..%5c..%5csecret.txt", 400},
      {"//secret.txt", 400},
      {"../secret.txt", 400},
      {"http://127.0.0.1/../secret.txt", 400},
      {"/api/v1/../../secret.txt", 400},
      {"/api/v1/versions/%2e%2e", 400},
      {"/tiles/%2e%2e/%2e%2e/secret.txt", 400},
      // Double encoding is decoded once: the literal names do not exist.
      {"/%252e%252e/secret.txt", 404},
      {"/%252e%252e%252fsecret.txt", 404},
      {"/..;/secret.txt", 404},
      {"/secret.txt", 404},
      {"/etc/passwd", 404},
  };
  for (const auto& [target, status] : cases) {
    const Response r = RawGet(port, target);
    EXPECT_EQ(r.result_int(), status) << target << " " << r.body();
    EXPECT_EQ(r.body().find("TOP-SECRET"), std::string::npos) << target;
    EXPECT_FALSE(ErrorOf(r).empty()) << target;
  }
  // A raw NUL in the request line: refused by the HTTP parser, nothing served.
  static constexpr char kNul[] = "GET /index.html\0/../secret.txt HTTP/1.1\r\nHost: x\r\n\r\n";
  Client c(port);
  c.WriteRaw(std::string(kNul, sizeof kNul - 1));
  const Response r = c.Read();
  EXPECT_EQ(r.result_int(), 400) << r.body();
  EXPECT_EQ(r.body().find("TOP-SECRET"), std::string::npos);
}

TEST_F(BadInput, BadTileCoordinatesAre400NamingTheFieldOutsideTheSite204) {
  auto server = Start();
  ASSERT_TRUE(server);
  Client c(server->port());
  const std::string centre = Centre(c).ToString();
  ASSERT_EQ(c.Get("/tiles/dem/" + centre + ".png").result_int(), 200);
  // target, status, a word the error message must hold
  const std::vector<std::tuple<std::string, int, std::string>> cases = {
      {"/tiles/dem/-1/0/0.png", 400, "tile z"},
      {"/tiles/dem/3/-5/0.png", 400, "tile x"},
      {"/tiles/dem/3/0/-1.png", 400, "tile y"},
      {"/tiles/dem/2147483648/0/0.png", 400, "tile z"},               // 2^31
      {"/tiles/dem/30/2147483648/0.png", 400, "tile x"},              // 2^31
      {"/tiles/dem/30/0/9223372036854775808.png", 400, "tile y"},     // 2^63
      {"/tiles/dem/1/18446744073709551616/0.png", 400, "tile x"},     // 2^64
      {"/tiles/dem/99999999999999999999999/0/0.png", 400, "tile z"},  // any length
      {"/tiles/dem/31/0/0.png", 400, "tile z"},                       // out of zoom
      {"/tiles/dem/3/8/0.png", 400, "tile x"},                        // x = 2^z
      {"/tiles/dem/3/0/8.png", 400, "tile y"},
      {"/tiles/dem/abc/0/0.png", 400, "tile z"},
      {"/tiles/dem/1e3/0/0.png", 400, "tile z"},
      {"/tiles/dem/0x10/0/0.png", 400, "tile z"},
      {"/tiles/dem/%2B1/0/0.png", 400, "tile z"},
      {"/tiles/dem/1/%201/0.png", 400, "tile x"},
      {"/tiles/dem/1/0/1.5.png", 404, "extension"},
      {"/tiles/mesh/-1/0/0.glb", 400, "tile z"},
      {"/tiles/diff/1/0/x.png?from=1&to=1", 400, "tile y"},
      {"/tiles/dem/" + centre + ".png?v=abc", 400, "'v'"},
      {"/tiles/dem/" + centre + ".png?v=9223372036854775808", 400, "'v'"},
      {"/tiles/dem/" + centre + ".png?v=-1", 404, "no version -1"},
      {"/tiles/dem/" + centre + ".png?v=2", 404, "no version 2"},
      {"/tiles/dem/" + centre + ".png?encoding=lerc", 400, "encoding"},
      {"/tiles/mesh/" + centre + ".glb?v=x", 400, "'v'"},
      {"/tiles/diff/" + centre + ".png?from=abc&to=1", 400, "from and to"},
      {"/tiles/diff/" + centre + ".png?from=1", 400, "from and to"},
  };
  for (const auto& [target, status, word] : cases) {
    c.WriteRaw("GET " + target + " HTTP/1.1\r\nHost: x\r\n\r\n");  // as sent
    const Response r = c.Read();
    EXPECT_EQ(r.result_int(), status) << target << " " << r.body();
    EXPECT_NE(ErrorOf(r).value("message", "").find(word), std::string::npos)
        << target << " " << r.body();
    EXPECT_TRUE(r.keep_alive()) << target;
  }
  // Valid tiles outside the site: 204, no body, cacheable.
  for (const std::string target :
       {"/tiles/dem/21/0/0.png", "/tiles/dem/30/1073741823/1073741823.f32",
        "/tiles/mesh/21/0/0.glb", "/tiles/diff/21/0/0.png?from=1&to=1"}) {
    const Response r = c.Get(target);
    EXPECT_EQ(r.result_int(), 204) << target << " " << r.body();
    EXPECT_TRUE(r.body().empty()) << target;
    EXPECT_FALSE(r[http::field::cache_control].empty()) << target;
  }
}

}  // namespace
}  // namespace strata::server::live
