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

/// A refusal of an HTTP call that retrying will not mend ends the watch (thrown as
/// Permanent); any other failure is returned, to be retried.
Error HttpFailed(const Error& e) {
  if (e.code == ErrorCode::kConflict || e.code == ErrorCode::kInvalidArgument ||
      e.code == ErrorCode::kNotFound)
    throw Permanent{e};
  return e;
}

/// Version `id` as a catch-up delivers it: its changes from the HTTP API in a `version`
/// message filtered by the subscription as the server would, with "catch_up":true.
Result<json> CatchUpMessage(Client& http_client, int64_t id, const Subscription& filter) {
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
  return m;
}

/// What a Run waits in and Stop() reaches: the io_context, the open WebSocket (if any)
/// and the backoff timer.
struct Transport {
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
  /// Closes the socket of the connection that ended, if one was opened, and drops it.
  void Close() {
    if (ws) {
      beast::error_code ignored;
      beast::get_lowest_layer(*ws).socket().close(ignored);
      ws.reset();
    }
  }
};

/// The connections of one Run, one after another, and what they share: the subscription,
/// the HTTP client of the catch-ups, the backoff and the last version delivered. Holds
/// references to the Watcher's options and flags, which outlive it.
class Subscriber {
 public:
  Subscriber(const Endpoint& endpoint, const ClientOptions& options, const WatchOptions& watch,
             const std::atomic<bool>& stop, std::atomic<int64_t>& last_version,
             Transport& transport, const std::function<void(const WatchEvent&)>& on_event)
      : endpoint_(endpoint),
        options_(options),
        watch_(watch),
        stop_(stop),
        last_version_(last_version),
        t_(transport),
        on_event_(on_event),
        filter_(FilterOf(watch)),
        subscribe_(SubscribeMessage(watch).dump()),
        http_client_(endpoint, options),
        rng_(std::random_device{}()),
        backoff_(watch.backoff_min),
        last_(watch.since) {}

  /// One connection: connect, subscribe, catch up, then read until it fails. Returns the
  /// failure to retry (ok after Stop()); throws Permanent for one that ends the watch.
  Result<void> Connection() {
    if (!last_) {  // before subscribing, so that nothing falls between the two
      auto latest = http_client_.Latest();
      if (!latest) return HttpFailed(latest.error());
      last_ = *latest;
    }
    auto opened = Open();
    if (!opened) return opened.error();
    if (!*opened) return {};  // Stop() came first
    if (auto r = Subscribe(); !r) return r;
    // Messages that arrive meanwhile wait in the socket; catch-up comes first.
    if (auto r = CatchUp(0); !r) return HttpFailed(r.error());
    backoff_ = watch_.backoff_min;  // this connection worked
    return ReadLoop();
  }

  /// After a connection ended with `ended`: reports it with the wait, waits the backoff
  /// with jitter (or until Stop()), and doubles the backoff up to backoff_max.
  void BackOff(const Result<void>& ended) {
    // Jitter: a fleet of clients must not reconnect in step after a server restart.
    std::uniform_real_distribution<double> jitter(0.8, 1.2);
    const auto wait = std::chrono::milliseconds(
        static_cast<int64_t>(static_cast<double>(backoff_.count()) * jitter(rng_)));
    WatchEvent e;
    e.kind = WatchEvent::Kind::kDisconnected;
    e.error = ended ? "connection ended" : ended.error().message;
    e.retry_in = wait;
    on_event_(e);
    t_.timer.expires_after(wait);
    detail::Run(t_.ioc, [&](auto done) { t_.timer.async_wait(done); });
    backoff_ = std::min(backoff_ * 2, watch_.backoff_max);
  }

 private:
  /// Resolves, connects and makes the WebSocket handshake, into t_.ws. False when Stop()
  /// came first; throws Permanent when the server refuses the token.
  Result<bool> Open() {
    tcp::resolver resolver(t_.ioc);
    beast::error_code ec;
    const auto results = resolver.resolve(endpoint_.host, endpoint_.port, ec);
    if (ec) return MakeError(ErrorCode::kIo, "resolve " + endpoint_.host + ": " + ec.message());
    t_.ws.emplace(t_.ioc);
    auto& ws = *t_.ws;
    beast::get_lowest_layer(ws).expires_after(options_.timeout);
    ec = detail::Run(t_.ioc,
                     [&](auto done) { beast::get_lowest_layer(ws).async_connect(results, done); });
    if (stop_) return false;
    if (ec) return MakeError(ErrorCode::kIo, "connect " + endpoint_.Url() + ": " + ec.message());
    beast::get_lowest_layer(ws).expires_never();
    Configure(ws);
    const std::string host = endpoint_.host + ":" + endpoint_.port;
    ec = detail::Run(t_.ioc,
                     [&](auto done) { ws.async_handshake(host, endpoint_.prefix + "/ws", done); });
    if (stop_) return false;
    if (ec == websocket::error::upgrade_declined) return Declined();
    if (ec) return MakeError(ErrorCode::kIo, endpoint_.Url() + "/ws: handshake: " + ec.message());
    return true;
  }

  /// The stream's timeouts (handshake, idle with keep-alive pings) and the handshake's
  /// subprotocols (the token goes as "bearer.TOKEN") and user agent.
  void Configure(websocket::stream<beast::tcp_stream>& ws) const {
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
  }

  /// The server declined the upgrade: a refusal of the token ends the watch (throws
  /// Permanent); anything else is an outage, to be retried.
  Error Declined() {
    // Why: an HTTP call with the same token tells a refusal from an outage.
    auto probe = http_client_.Get("/api/v1/site");
    if (probe && (probe->status == 401 || probe->status == 403))
      throw Permanent{MakeError(
          ErrorCode::kConflict,
          endpoint_.Url() + "/ws: " + std::to_string(probe->status) + ": " + probe->ErrorText())};
    return MakeError(ErrorCode::kIo, endpoint_.Url() + "/ws: the server declined the upgrade");
  }

  /// Sends the subscribe message and reports the connection.
  Result<void> Subscribe() {
    auto& ws = *t_.ws;
    ws.text(true);
    const auto ec =
        detail::Run(t_.ioc, [&](auto done) { ws.async_write(net::buffer(subscribe_), done); });
    if (ec) return MakeError(ErrorCode::kIo, endpoint_.Url() + "/ws: subscribe: " + ec.message());
    WatchEvent e;
    e.kind = WatchEvent::Kind::kConnected;
    e.message = json::parse(subscribe_);
    on_event_(e);
    return {};
  }

  /// Reads and handles the server's messages until the connection fails or Stop().
  Result<void> ReadLoop() {
    auto& ws = *t_.ws;
    beast::flat_buffer buffer;
    while (!stop_) {
      buffer.clear();
      const auto ec = detail::Run(t_.ioc, [&](auto done) { ws.async_read(buffer, done); });
      if (ec == websocket::error::closed)
        return MakeError(ErrorCode::kIo,
                         endpoint_.Url() + "/ws: the server closed: " +
                             std::string(ws.reason().reason.data(), ws.reason().reason.size()));
      if (ec) return MakeError(ErrorCode::kIo, endpoint_.Url() + "/ws: read: " + ec.message());
      json m = json::parse(beast::buffers_to_string(buffer.data()), nullptr, false);
      if (!m.is_object()) continue;  // not ours to judge; the server speaks JSON
      if (auto r = Handle(std::move(m)); !r) return r;
    }
    return {};
  }

  /// One server message: an error ends the watch (throws Permanent); a version is
  /// delivered once, after the versions of a gap before it; a resync is delivered, then
  /// caught up on; anything else is delivered as it is.
  Result<void> Handle(json m) {
    const std::string type = m.value("type", "");
    if (type == "error")
      throw Permanent{MakeError(ErrorCode::kInvalidArgument,
                                endpoint_.Url() + "/ws refused: " + m.value("message", ""))};
    if (type == "version") {
      const int64_t id = m.value("id", int64_t{0});
      if (id <= *last_) return {};  // delivered by a catch-up already
      if (id > *last_ + 1) {        // a gap: fill it from the API first
        if (auto r = CatchUp(id - 1); !r) return r.error();
      }
      Deliver(std::move(m), id);
    } else if (type == "resync") {
      Emit(std::move(m));
      if (auto r = CatchUp(0); !r) return r.error();
    } else {
      Emit(std::move(m));
    }
    return {};
  }

  /// Delivers the versions committed after *last_, up to `until` (0 = all), from the HTTP
  /// API.
  Result<void> CatchUp(int64_t until) {
    auto versions = http_client_.Versions(*last_);
    if (!versions) return versions.error();
    for (const json& v : *versions) {
      const int64_t id = v.value("id", int64_t{0});
      if (id <= *last_ || (until && id > until)) continue;
      auto m = CatchUpMessage(http_client_, id, filter_);
      if (!m) return m.error();
      Deliver(std::move(*m), id);
    }
    return {};
  }

  /// Hands version message `m` (of `id`) to the caller and marks it delivered.
  void Deliver(json m, int64_t id) {
    Emit(std::move(m));
    *last_ = id;
    last_version_ = id;
  }

  /// Hands a message to the caller.
  void Emit(json m) {
    WatchEvent e;
    e.kind = WatchEvent::Kind::kMessage;
    e.message = std::move(m);
    on_event_(e);
  }

  const Endpoint& endpoint_;
  const ClientOptions& options_;
  const WatchOptions& watch_;
  const std::atomic<bool>& stop_;
  std::atomic<int64_t>& last_version_;
  Transport& t_;
  const std::function<void(const WatchEvent&)>& on_event_;

  const Subscription filter_;
  const std::string subscribe_;
  Client http_client_;
  std::mt19937 rng_;
  std::chrono::milliseconds backoff_;
  /// The last version delivered; unset until the first connection when `since` is unset.
  std::optional<int64_t> last_;
};

}  // namespace

/// The transport of the current Run, which Stop() reaches through session_.
struct Watcher::Session : Transport {};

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
  if (std::string why; !watch_.IsValid(&why))
    return MakeError(ErrorCode::kInvalidArgument, "watch options: " + why);
  if (std::string why; !options_.IsValid(&why))
    return MakeError(ErrorCode::kInvalidArgument, "client options: " + why);
  auto session = std::make_shared<Session>();
  {
    std::lock_guard lock(mu_);
    session_ = session;
  }
  Subscriber subscriber(endpoint_, options_, watch_, stop_, last_version_, *session, on_event);
  while (!stop_) {
    Result<void> r = Error{};
    try {
      r = subscriber.Connection();
    } catch (const Permanent& p) {
      if (session->ws) session->ws.reset();
      return p.error;
    }
    session->Close();
    if (stop_) break;
    subscriber.BackOff(r);
  }
  std::lock_guard lock(mu_);
  session_.reset();
  return {};
}

}  // namespace strata::client
