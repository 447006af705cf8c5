// strata::client::Watcher: WS /ws with reconnects, backoff and catch-up over HTTP.
#include "strata/client/watch.h"

#include <algorithm>
#include <boost/asio/connect.hpp>
#include <boost/asio/ip/tcp.hpp>
#include <boost/asio/post.hpp>
#include <boost/asio/steady_timer.hpp>
#include <boost/beast/core.hpp>
#include <boost/beast/websocket.hpp>
#include <map>
#include <optional>
#include <random>

#include "beast_run.h"
#include "strata/core/tiles.h"
#include "strata/core/ws_messages.h"

namespace strata::client {

namespace beast = boost::beast;
namespace http = beast::http;
namespace websocket = beast::websocket;
namespace net = boost::asio;
using tcp = net::ip::tcp;
using nlohmann::json;

json SubscribeMessage(const WatchOptions& w) {
  json j = {{"type", "subscribe"}};
  if (!w.layers.empty()) j["layers"] = w.layers;
  if (w.bbox) j["bbox"] = *w.bbox;
  if (w.zooms) j["zooms"] = *w.zooms;
  return j;
}

namespace {

/// The subscription as the server applies it, for filtering catch-up versions alike.
Subscription FilterOf(const WatchOptions& w) {
  Subscription s;
  s.layers = w.layers;
  std::sort(s.layers.begin(), s.layers.end());
  if (w.bbox) {
    s.west_deg = (*w.bbox)[0];
    s.south_deg = std::max((*w.bbox)[1], -kMaxMercatorLat_deg);
    s.east_deg = (*w.bbox)[2];
    s.north_deg = std::min((*w.bbox)[3], kMaxMercatorLat_deg);
  }
  if (w.zooms) {
    s.min_zoom = (*w.zooms)[0];
    s.max_zoom = (*w.zooms)[1];
  }
  return s;
}

/// A failure that ends Run rather than being retried.
struct Permanent {
  Error error;
};

}  // namespace

struct Watcher::Session {
  net::io_context ioc;
  std::optional<websocket::stream<beast::tcp_stream>> ws;
  net::steady_timer timer{ioc};

  /// Cancels whatever Run is waiting for; posted by Stop().
  void Cancel() {
    timer.cancel();
    if (ws) {
      beast::error_code ignored;
      beast::get_lowest_layer(*ws).socket().shutdown(tcp::socket::shutdown_both, ignored);
      beast::get_lowest_layer(*ws).cancel();
    }
  }
};

Watcher::Watcher(Endpoint endpoint, ClientOptions options, WatchOptions watch)
    : endpoint_(std::move(endpoint)), options_(std::move(options)), watch_(std::move(watch)) {}

Watcher::~Watcher() { Stop(); }

void Watcher::Stop() {
  stop_ = true;
  std::lock_guard lock(mu_);
  // A weak reference: the handler lives in the session's own io_context, and one that
  // is never run (Stop after Run returned) must not keep the session alive (a cycle
  // LeakSanitizer found).
  if (auto s = session_)
    net::post(s->ioc, [w = std::weak_ptr<Session>(s)] {
      if (auto s = w.lock()) s->Cancel();
    });
}

Result<void> Watcher::Run(const std::function<void(const WatchEvent&)>& on_event) {
  auto session = std::make_shared<Session>();
  {
    std::lock_guard lock(mu_);
    session_ = session;
  }
  Session& s = *session;
  const Subscription filter = FilterOf(watch_);
  const std::string subscribe = SubscribeMessage(watch_).dump();
  Client http_client(endpoint_, options_);
  std::mt19937 rng(std::random_device{}());
  auto backoff = watch_.backoff_min;
  // The last version delivered; unset until the first connection when `since` is unset.
  std::optional<int64_t> last = watch_.since;

  auto emit_message = [&](json m) {
    WatchEvent e;
    e.kind = WatchEvent::Kind::kMessage;
    e.message = std::move(m);
    on_event(e);
  };
  // Versions committed after *last, up to `until` (0 = all), from the HTTP API.
  auto catch_up = [&](int64_t until) -> Result<void> {
    auto versions = http_client.Versions(*last);
    if (!versions) return versions.error();
    for (const json& v : *versions) {
      const int64_t id = v.value("id", int64_t{0});
      if (id <= *last || (until && id > until)) continue;
      auto changes = http_client.GetJson("/api/v1/versions/" + std::to_string(id) + "/changes");
      if (!changes) return changes.error();
      std::map<std::string, std::vector<TileId>> changed;
      for (const char* key : {"changed", "removed"}) {
        if (!changes->contains(key)) continue;
        for (const auto& [layer, tiles] : (*changes)[key].items())
          for (const auto& t : tiles)
            changed[layer].push_back({t.at(0).get<int>(), t.at(1).get<int>(), t.at(2).get<int>()});
      }
      for (auto& [layer, tiles] : changed) std::sort(tiles.begin(), tiles.end());
      json m = json::parse(VersionMessage(id, changed, &filter));
      m["catch_up"] = true;
      emit_message(std::move(m));
      *last = id;
      last_version_ = id;
    }
    return {};
  };
  // A refusal of an HTTP call that retrying will not mend ends the watch.
  auto http_failed = [&](const Error& e) -> Error {
    if (e.code == ErrorCode::kConflict || e.code == ErrorCode::kInvalidArgument ||
        e.code == ErrorCode::kNotFound)
      throw Permanent{e};
    return e;
  };
  // One connection: connect, subscribe, catch up, then read until it fails.
  auto connection = [&]() -> Result<void> {
    if (!last) {  // before subscribing, so that nothing falls between the two
      auto latest = http_client.Latest();
      if (!latest) return http_failed(latest.error());
      last = *latest;
    }
    tcp::resolver resolver(s.ioc);
    beast::error_code ec;
    const auto results = resolver.resolve(endpoint_.host, endpoint_.port, ec);
    if (ec) return MakeError(ErrorCode::kIo, "resolve " + endpoint_.host + ": " + ec.message());
    s.ws.emplace(s.ioc);
    auto& ws = *s.ws;
    beast::get_lowest_layer(ws).expires_after(options_.timeout);
    ec = detail::Run(s.ioc,
                     [&](auto done) { beast::get_lowest_layer(ws).async_connect(results, done); });
    if (stop_) return {};
    if (ec) return MakeError(ErrorCode::kIo, "connect " + endpoint_.Url() + ": " + ec.message());
    beast::get_lowest_layer(ws).expires_never();
    websocket::stream_base::timeout t{};
    t.handshake_timeout = options_.timeout;
    t.idle_timeout = watch_.idle_timeout;
    t.keep_alive_pings = true;
    ws.set_option(t);
    const std::string protocols =
        options_.token.empty() ? "strata.v1" : "strata.v1, bearer." + options_.token;
    ws.set_option(websocket::stream_base::decorator([protocols](websocket::request_type& r) {
      r.set(http::field::sec_websocket_protocol, protocols);
      r.set(http::field::user_agent, "strata-client/1");
    }));
    const std::string host = endpoint_.host + ":" + endpoint_.port;
    ec = detail::Run(s.ioc,
                     [&](auto done) { ws.async_handshake(host, endpoint_.prefix + "/ws", done); });
    if (stop_) return {};
    if (ec == websocket::error::upgrade_declined) {
      // Why: an HTTP call with the same token tells a refusal from an outage.
      auto probe = http_client.Get("/api/v1/site");
      if (probe && (probe->status == 401 || probe->status == 403))
        throw Permanent{MakeError(
            ErrorCode::kConflict,
            endpoint_.Url() + "/ws: " + std::to_string(probe->status) + ": " + probe->ErrorText())};
      return MakeError(ErrorCode::kIo, endpoint_.Url() + "/ws: the server declined the upgrade");
    }
    if (ec) return MakeError(ErrorCode::kIo, endpoint_.Url() + "/ws: handshake: " + ec.message());
    ws.text(true);
    ec = detail::Run(s.ioc, [&](auto done) { ws.async_write(net::buffer(subscribe), done); });
    if (ec) return MakeError(ErrorCode::kIo, endpoint_.Url() + "/ws: subscribe: " + ec.message());
    {
      WatchEvent e;
      e.kind = WatchEvent::Kind::kConnected;
      e.message = json::parse(subscribe);
      on_event(e);
    }
    // Messages that arrive meanwhile wait in the socket; catch-up comes first.
    if (auto r = catch_up(0); !r) return http_failed(r.error());
    backoff = watch_.backoff_min;  // this connection worked
    beast::flat_buffer buffer;
    while (!stop_) {
      buffer.clear();
      ec = detail::Run(s.ioc, [&](auto done) { ws.async_read(buffer, done); });
      if (ec) {
        if (ec == websocket::error::closed)
          return MakeError(ErrorCode::kIo,
                           endpoint_.Url() + "/ws: the server closed: " +
                               std::string(ws.reason().reason.data(), ws.reason().reason.size()));
        return MakeError(ErrorCode::kIo, endpoint_.Url() + "/ws: read: " + ec.message());
      }
      json m = json::parse(beast::buffers_to_string(buffer.data()), nullptr, false);
      if (!m.is_object()) continue;  // not ours to judge; the server speaks JSON
      const std::string type = m.value("type", "");
      if (type == "error")
        throw Permanent{MakeError(ErrorCode::kInvalidArgument,
                                  endpoint_.Url() + "/ws refused: " + m.value("message", ""))};
      if (type == "version") {
        const int64_t id = m.value("id", int64_t{0});
        if (id <= *last) continue;  // delivered by a catch-up already
        if (id > *last + 1) {       // a gap: fill it from the API first
          if (auto r = catch_up(id - 1); !r) return r.error();
        }
        emit_message(std::move(m));
        *last = id;
        last_version_ = id;
      } else if (type == "resync") {
        emit_message(std::move(m));
        if (auto r = catch_up(0); !r) return r.error();
      } else {
        emit_message(std::move(m));
      }
    }
    return {};
  };

  while (!stop_) {
    Result<void> r = Error{};
    try {
      r = connection();
    } catch (const Permanent& p) {
      if (s.ws) s.ws.reset();
      return p.error;
    }
    if (s.ws) {
      beast::error_code ignored;
      beast::get_lowest_layer(*s.ws).socket().close(ignored);
      s.ws.reset();
    }
    if (stop_) break;
    // Jitter: a fleet of clients must not reconnect in step after a server restart.
    std::uniform_real_distribution<double> jitter(0.8, 1.2);
    const auto wait = std::chrono::milliseconds(
        static_cast<int64_t>(static_cast<double>(backoff.count()) * jitter(rng)));
    WatchEvent e;
    e.kind = WatchEvent::Kind::kDisconnected;
    e.error = r ? "connection ended" : r.error().message;
    e.retry_in = wait;
    on_event(e);
    s.timer.expires_after(wait);
    detail::Run(s.ioc, [&](auto done) { s.timer.async_wait(done); });
    backoff = std::min(backoff * 2, watch_.backoff_max);
  }
  std::lock_guard lock(mu_);
  session_.reset();
  return {};
}

}  // namespace strata::client
