/// @file live_server.h
/// @brief Test helpers for the real server over 127.0.0.1: a synchronous Beast HTTP and
/// WebSocket client whose blocking reads are cut off by a watchdog (so a server that never
/// answers fails a test instead of hanging it), and a fixture that simulates the `small`
/// scenario and ingests it once per test suite.
#pragma once

#include <gtest/gtest.h>
#include <sys/socket.h>
#include <unistd.h>

#include <boost/asio/connect.hpp>
#include <boost/asio/ip/tcp.hpp>
#include <boost/beast/core.hpp>
#include <boost/beast/http.hpp>
#include <boost/beast/websocket.hpp>
#include <chrono>
#include <condition_variable>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <mutex>
#include <nlohmann/json.hpp>
#include <optional>
#include <string>
#include <thread>
#include <utility>
#include <vector>

#include "strata/core/tiles.h"
#include "strata/ingest/ingest_log.h"
#include "strata/server/auth.h"
#include "strata/server/http_server.h"
#include "strata/sim/simulator.h"

namespace strata::server::live {

namespace fs = std::filesystem;
namespace beast = boost::beast;
namespace http = beast::http;
namespace websocket = beast::websocket;
namespace net = boost::asio;
using tcp = net::ip::tcp;
using nlohmann::json;
using Response = http::response<http::string_body>;
using Headers = std::vector<std::pair<std::string, std::string>>;
using namespace std::chrono_literals;

/// How many times longer the waits and latency bounds of the live tests are in a
/// sanitized build (preset asan), which runs a survey's ingest several times slower.
#if defined(__SANITIZE_ADDRESS__)
inline constexpr int kSlowBuild = 4;
#else
inline constexpr int kSlowBuild = 1;
#endif

/// Shuts a socket down (both ways) if it is still in use after `timeout`, which ends any
/// blocking read or write on it with an error.
class Watchdog {
 public:
  Watchdog(int fd, std::chrono::milliseconds timeout)
      : thread_([this, fd, timeout] {
          std::unique_lock lock(mu_);
          if (!cv_.wait_for(lock, timeout, [this] { return done_; })) ::shutdown(fd, SHUT_RDWR);
        }) {}
  ~Watchdog() {
    {
      std::lock_guard lock(mu_);
      done_ = true;
    }
    cv_.notify_all();
    thread_.join();
  }

 private:
  std::mutex mu_;
  std::condition_variable cv_;
  bool done_ = false;
  std::thread thread_;
};

/// A request with Host set; a body gets a Content-Length.
inline http::request<http::string_body> Request(http::verb verb, const std::string& target,
                                                const Headers& headers = {},
                                                std::string body = {}) {
  http::request<http::string_body> r{verb, target, 11};
  r.set(http::field::host, "127.0.0.1");
  for (const auto& [k, v] : headers) r.set(k, v);
  r.body() = std::move(body);
  r.prepare_payload();
  return r;
}

/// A new token file at `path` with an ingest token and a read token (returned in that
/// order), reads open or token-protected.
inline std::pair<std::string, std::string> WriteTokens(const std::string& path, ReadAccess read) {
  fs::remove(path);
  auto ingest = AddToken(path, "asv-1", Role::kIngest);
  auto reader = AddToken(path, "viewer", Role::kRead);
  EXPECT_TRUE(ingest.ok() && reader.ok());
  if (read == ReadAccess::kToken) {
    auto file = ReadTokenFile(path);
    EXPECT_TRUE(file.ok());
    file->read = ReadAccess::kToken;
    std::ofstream(path) << SerializeTokenFile(*file);
  }
  return {ingest.ok() ? *ingest : "", reader.ok() ? *reader : ""};
}

/// The native-zoom tile at the centre of a TileJSON's bounds.
inline TileId CentreTile(const json& tilejson) {
  const auto& b = tilejson.at("bounds");
  double x_m = 0, y_m = 0;
  LonLatToMercator((b[0].get<double>() + b[2].get<double>()) / 2,
                   (b[1].get<double>() + b[3].get<double>()) / 2, x_m, y_m);
  return TileAt(x_m, y_m, tilejson.at("maxzoom").get<int>());
}

/// One keep-alive HTTP/1.1 connection.
class Client {
 public:
  explicit Client(uint16_t port, std::chrono::milliseconds timeout = 120s * kSlowBuild)
      : socket_(ioc_) {
    socket_.connect({net::ip::make_address("127.0.0.1"), port});
    watchdog_.emplace(socket_.native_handle(), timeout);
  }

  void Write(const http::request<http::string_body>& r) { http::write(socket_, r); }
  /// Bytes as they are: no client-side normalization of the target.
  void WriteRaw(std::string_view bytes) { net::write(socket_, net::buffer(bytes)); }
  /// The next response; `ec` (if given) gets a read error instead of a throw.
  Response Read(beast::error_code* ec = nullptr) {
    http::response_parser<http::string_body> p;
    p.body_limit(64 << 20);
    beast::error_code e;
    http::read(socket_, buffer_, p, e);
    if (ec) {
      *ec = e;
    } else if (e) {
      throw beast::system_error(e);
    }
    return p.release();
  }
  Response Send(const http::request<http::string_body>& r) {
    Write(r);
    return Read();
  }
  Response Get(const std::string& target, const Headers& headers = {}) {
    return Send(Request(http::verb::get, target, headers));
  }
  /// What a read gets once the server has nothing more to say: EOF (or an error).
  beast::error_code ReadEnd() {
    char byte = 0;
    beast::error_code ec;
    socket_.read_some(net::buffer(&byte, 1), ec);
    return ec ? ec : beast::error_code(net::error::message_size);  // message_size: got a byte
  }

 private:
  net::io_context ioc_;
  tcp::socket socket_;
  beast::flat_buffer buffer_;
  std::optional<Watchdog> watchdog_;  // last: stops before the socket closes
};

/// An opening handshake written by hand, to see the server's whole answer (Beast 1.74's
/// client handshake does not return the response when the upgrade is declined).
inline Response RawUpgrade(uint16_t port, const std::string& target, const std::string& protocols) {
  Client c(port);
  std::string req = "GET " + target +
                    " HTTP/1.1\r\nHost: 127.0.0.1\r\nUpgrade: websocket\r\n"
                    "Connection: Upgrade\r\nSec-WebSocket-Key: dGhlIHNhbXBsZSBub25jZQ==\r\n"
                    "Sec-WebSocket-Version: 13\r\n";
  if (!protocols.empty()) req += "Sec-WebSocket-Protocol: " + protocols + "\r\n";
  c.WriteRaw(req + "\r\n");
  return c.Read();
}

/// One WebSocket connection to /ws (or another target).
class WsClient {
 public:
  explicit WsClient(uint16_t port, std::chrono::milliseconds timeout = 120s * kSlowBuild)
      : ws_(ioc_) {
    ws_.next_layer().connect({net::ip::make_address("127.0.0.1"), port});
    watchdog_.emplace(ws_.next_layer().native_handle(), timeout);
  }
  /// The opening handshake offering `protocols` (Sec-WebSocket-Protocol, "" = none).
  /// Returns the server's HTTP response; `ec` is set if it declined the upgrade.
  websocket::response_type Handshake(const std::string& target, const std::string& protocols,
                                     beast::error_code& ec) {
    ws_.set_option(websocket::stream_base::decorator([protocols](websocket::request_type& r) {
      if (!protocols.empty()) r.set(http::field::sec_websocket_protocol, protocols);
    }));
    websocket::response_type res;
    ws_.handshake(res, "127.0.0.1", target, ec);
    return res;
  }
  void Send(const std::string& text) {
    ws_.text(true);
    ws_.write(net::buffer(text));
  }
  /// The next text message; throws on a read error (a close frame included).
  json Receive() {
    beast::flat_buffer b;
    ws_.read(b);
    return json::parse(beast::buffers_to_string(b.data()));
  }
  /// The next read's error: websocket::error::closed after a close frame.
  beast::error_code ReceiveError() {
    beast::flat_buffer b;
    beast::error_code ec;
    while (!ec) ws_.read(b, ec);
    return ec;
  }
  websocket::stream<tcp::socket>& stream() { return ws_; }

 private:
  net::io_context ioc_;
  websocket::stream<tcp::socket> ws_;
  std::optional<Watchdog> watchdog_;
};

/// A store of the simulated `small` survey, built once per test suite, with a version
/// every 20 s of data; servers over it or over a copy of it.
class LiveServer : public ::testing::Test {
 protected:
  static void SetUpTestSuite() {
    root_ = fs::temp_directory_path() / ("strata-live-" + std::to_string(::getpid()));
    fs::remove_all(root_);
    const auto t0 = std::chrono::steady_clock::now();
    sim::SimOptions c;
    ASSERT_TRUE(sim::ScenarioConfig("small", c));
    auto s = sim::Simulate(c, (root_ / "sim").string());
    ASSERT_TRUE(s.ok()) << s.error().message;
    const auto t1 = std::chrono::steady_clock::now();
    ingest::IngestOptions o;
    o.log_path = (root_ / "sim/survey.slog").string();
    o.store_dir = (root_ / "store").string();
    o.poses_path = (root_ / "sim/truth/trajectory.tum").string();  // no localization
    o.version_every_s = 20;
    auto r = ingest::IngestLog(o);
    ASSERT_TRUE(r.ok()) << r.error().message;
    versions_ = static_cast<int64_t>(r->versions.size());
    ASSERT_GE(versions_, 3);
    const auto t2 = std::chrono::steady_clock::now();
    std::printf("fixture: simulated in %.1f s, %lld versions ingested in %.1f s\n",
                std::chrono::duration<double>(t1 - t0).count(), static_cast<long long>(versions_),
                std::chrono::duration<double>(t2 - t1).count());
  }
  static void TearDownTestSuite() { fs::remove_all(root_); }
  void SetUp() override { ASSERT_GE(versions_, 3) << "the fixture store was not built"; }

  static std::string Store() { return (root_ / "store").string(); }
  /// A copy of the fixture store, for a test that ingests into it.
  static std::string CopyStore(const std::string& name) {
    const fs::path dst = root_ / name;
    fs::remove_all(dst);
    fs::copy(root_ / "store", dst, fs::copy_options::recursive);
    return dst.string();
  }
  /// A second survey of the same site (seed 2), simulated on first use.
  static std::string SecondLog() {
    const fs::path dir = root_ / "sim2";
    if (!fs::exists(dir / "survey.slog")) {
      sim::SimOptions c;
      EXPECT_TRUE(sim::ScenarioConfig("small", c));
      c.seed = 2;
      auto s = sim::Simulate(c, dir.string());
      EXPECT_TRUE(s.ok()) << s.error().message;
    }
    return (dir / "survey.slog").string();
  }
  static std::string ReadFile(const std::string& path) {
    std::ifstream in(path, std::ios::binary);
    return {std::istreambuf_iterator<char>(in), {}};
  }
  /// A token file at `name` with an ingest token and a read token (returned in that
  /// order), reads open or token-protected.
  static std::pair<std::string, std::string> MakeTokens(const std::string& name, ReadAccess read) {
    return WriteTokens((root_ / name).string(), read);
  }
  static std::string AuthPath(const std::string& name) { return (root_ / name).string(); }

  /// A server on an ephemeral port; `o.store_dir` defaults to the fixture store.
  static std::unique_ptr<Server> Start(ServerOptions o = {}) {
    if (o.store_dir.empty()) o.store_dir = Store();
    o.bind = "127.0.0.1:0";
    auto s = Server::Start(o);
    EXPECT_TRUE(s.ok()) << s.error().message;
    return s.ok() ? std::move(*s) : nullptr;
  }

  static inline fs::path root_;
  static inline int64_t versions_ = 0;
};

}  // namespace strata::server::live
