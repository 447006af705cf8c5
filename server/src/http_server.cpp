// The Beast half of the server: listener, HTTP session, WebSocket session, shared state
// (after Beast's example/websocket/server/chat-multi, Boost 1.74).
#include "strata/server/http_server.h"

#include <boost/asio/dispatch.hpp>
#include <boost/asio/signal_set.hpp>
#include <boost/asio/steady_timer.hpp>
#include <boost/asio/thread_pool.hpp>
#include <boost/beast/core.hpp>
#include <boost/beast/http.hpp>
#include <boost/beast/ssl.hpp>
#include <boost/beast/websocket.hpp>
#include <boost/beast/websocket/ssl.hpp>
#include <filesystem>
#include <thread>

#include "response_cache.h"
#include "server_state.h"
#include "ws_ingest.h"
#include "ws_session.h"

namespace strata::server {
namespace {

namespace beast = boost::beast;
namespace http = beast::http;
namespace websocket = beast::websocket;
namespace net = boost::asio;
using tcp = net::ip::tcp;

/// The request as the handler sees it: the method, the target and the headers the
/// handler and the session read (copying every header cost more than the rest of a
/// cached tile's answer).
HttpRequest ToRequest(const http::request_header<>& h) {
  HttpRequest r;
  r.method = std::string(h.method_string());
  r.target = std::string(h.target());
  static constexpr std::pair<http::field, const char*> kRead[] = {
      {http::field::accept_encoding, "accept-encoding"},
      {http::field::authorization, "authorization"},
      {http::field::expect, "expect"},
      {http::field::host, "host"},
      {http::field::if_none_match, "if-none-match"},
      {http::field::sec_websocket_protocol, "sec-websocket-protocol"}};
  for (const auto& [field, name] : kRead) {
    if (auto it = h.find(field); it != h.end()) r.headers[name] = std::string(it->value());
  }
  return r;
}

using ws_session::WsSession;
using TlsStream = beast::ssl_stream<beast::tcp_stream>;

/// One HTTP connection: reads a header, then its body (a string, or a file for an
/// ingest), answers with HandleRequest, or hands the stream to a WebSocket session.
/// `Stream`: beast::tcp_stream, or TlsStream (HTTPS: the TLS handshake first, a TLS
/// shutdown last; Beast's advanced_server_flex example).
template <class Stream>
class HttpSession : public Stoppable, public std::enable_shared_from_this<HttpSession<Stream>> {
  static constexpr bool kTls = std::is_same_v<Stream, TlsStream>;

 public:
  HttpSession(tcp::socket&& socket, std::shared_ptr<SharedState> state,
              ResponseCache* cache) requires(!kTls)
      : stream_(std::move(socket)), state_(std::move(state)), cache_(cache) {}
  HttpSession(tcp::socket&& socket, net::ssl::context& tls, std::shared_ptr<SharedState> state,
              ResponseCache* cache) requires kTls : stream_(std::move(socket), tls),
                                                    state_(std::move(state)),
                                                    cache_(cache) {}
  ~HttpSession() override {
    state_->Untrack(this);
    --state_->connections;
  }

  void StopIfIdle() override {
    net::post(stream_.get_executor(), [self = this->shared_from_this()] {
      if (self->idle_ && self->buffer_.size() == 0) beast::get_lowest_layer(self->stream_).cancel();
    });
  }

  void Run() {
    state_->Track(this, this->weak_from_this());
    if constexpr (kTls) {
      net::dispatch(stream_.get_executor(), [self = this->shared_from_this()] {
        self->Lowest().expires_after(self->state_->options.read_timeout);
        self->stream_.async_handshake(net::ssl::stream_base::server, [self](beast::error_code ec) {
          if (ec) return;  // not TLS, or a bad handshake: closed
          self->DoRead();
        });
      });
    } else {
      net::dispatch(stream_.get_executor(),
                    beast::bind_front_handler(&HttpSession::DoRead, this->shared_from_this()));
    }
  }

 private:
  void DoRead() {
    if (state_->stopping) return DoClose();
    header_.emplace();
    header_->header_limit(static_cast<uint32_t>(state_->options.max_header_bytes));
    // Beast checks a Content-Length against the limit as soon as the header is parsed,
    // before the route (and so its limit) is known: the larger one here, the route's in
    // OnHeader / StartIngest.
    header_->body_limit(
        std::max<uint64_t>(state_->options.max_body_bytes, state_->options.max_ingest_bytes));
    Lowest().expires_after(first_ ? state_->options.read_timeout : state_->options.idle_timeout);
    first_ = false;
    idle_ = true;
    http::async_read_header(
        stream_, buffer_, *header_,
        beast::bind_front_handler(&HttpSession::OnHeader, this->shared_from_this()));
  }

  void OnHeader(beast::error_code ec, size_t) {
    idle_ = false;
    if (ec == http::error::end_of_stream || ec == beast::error::timeout ||
        ec == net::error::operation_aborted || ec == net::ssl::error::stream_truncated)
      return DoClose();
    started_ = std::chrono::steady_clock::now();
    if (ec == http::error::header_limit) return SendError(431, ec.message(), false);
    if (ec == http::error::body_limit) return SendError(413, ec.message(), false);
    if (ec) return SendError(400, ec.message(), false);
    const auto& h = header_->get();
    keep_alive_ = h.keep_alive();
    if (TryCached(h)) return;
    const HttpRequest req = ToRequest(h.base());
    if (websocket::is_upgrade(h)) return Upgrade(req);
    if (h.method() == http::verb::post && h.target().starts_with("/api/v1/ingest"))
      return StartIngest(req);
    // Any other request: its (small) body into a string, then the pure handler.
    if (header_->content_length().value_or(0) > state_->options.max_body_bytes)
      return SendError(413, "request body too large", false);
    body_.emplace(std::move(*header_));
    body_->body_limit(state_->options.max_body_bytes);  // a chunked body
    Lowest().expires_after(state_->options.read_timeout);
    http::async_read(stream_, buffer_, *body_,
                     beast::bind_front_handler(&HttpSession::OnBody, this->shared_from_this()));
  }

  void OnBody(beast::error_code ec, size_t) {
    if (ec == http::error::body_limit) return SendError(413, "request body too large", false);
    if (ec) return DoClose();
    HttpRequest req = ToRequest(body_->get().base());
    if (!IsSlowRoute(req.target) || !state_->run_slow)
      return Send(HandleRequest(req, state_->context));
    // Seconds of work (reconstructing two versions for a diff, hashing every row): on
    // the pool, the answer posted back to this connection's strand. The connection reads
    // nothing more meanwhile, so pipelined answers stay in order.
    if (state_->slow_requests.fetch_add(1) >= SharedState::kMaxSlowRequests) {
      --state_->slow_requests;
      return Send(
          ErrorResponse(503, "too many diff and verify requests in progress; retry later", "busy"));
    }
    state_->metrics.AddSlowRequests(1);
    state_->run_slow([self = this->shared_from_this(), req = std::move(req)] {
      HttpResponse r = HandleRequest(req, self->state_->context);
      --self->state_->slow_requests;
      self->state_->metrics.AddSlowRequests(-1);
      net::post(self->stream_.get_executor(),
                [self, r = std::move(r)]() mutable { self->Send(std::move(r)); });
    });
  }

  /// A cached answer for a bodyless tile GET, written at once; false (and the key noted
  /// for Send to fill) if there is none.
  bool TryCached(const http::request_header<>& h) {
    fill_cache_ = false;
    const std::string_view target(h.target().data(), h.target().size());
    if (!cache_ || h.method() != http::verb::get || !keep_alive_ ||
        !(target.starts_with("/tiles/dem/") || target.starts_with("/tiles/mesh/")) ||
        h.count(http::field::if_none_match) || h.count(http::field::content_length) ||
        h.count(http::field::transfer_encoding) || h.count(http::field::upgrade) ||
        state_->ReadsNeedToken())
      return false;
    const auto ae = h.find(http::field::accept_encoding);
    const bool gzip = ae != h.end() && ae->value().find("gzip") != beast::string_view::npos;
    latest_ = state_->service->latest();
    key_.assign(target.data(), target.size());
    key_ += gzip ? "\n1\n" : "\n0\n";
    key_ += std::to_string(latest_);
    const ResponseCache::Entry* hit = cache_->Find(key_);
    if (!hit) {
      fill_cache_ = true;  // Send keeps the answer under key_
      return false;
    }
    header_.reset();
    WriteResponse(hit->head, hit->body, true, hit->route, 200);
    return true;
  }

  void Upgrade(const HttpRequest& req) {
    auto proto = ParseWsProtocols(req.Header("sec-websocket-protocol"));
    if (!proto) return SendError(400, proto.error().message, false);
    auto target = ParseTarget(req.target);
    if (!target) return SendError(400, target.error().message, false);
    const bool ingest = target->segments == std::vector<std::string>{"ingest"};
    if (!ingest && target->segments != std::vector<std::string>{"ws"})
      return SendError(404, "WebSockets are served on /ws and /ingest", false);
    if (proto->token && !proto->strata_v1)
      return SendError(400, "a bearer subprotocol needs strata.v1 offered too", false);
    if (state_->ReadsNeedToken() || ingest) {
      std::optional<Principal> who = Authenticate(req, state_->context);  // a logger's header
      if (!who && proto->token) who = state_->auth.Authorize(*proto->token);
      if (!who) {
        if (auto t = target->Get("ticket")) who = state_->tickets.Redeem(*t);
      }
      if (!who)
        return SendError(401, "a token (subprotocol bearer.<token>) or a ticket is needed", false);
      if (ingest && !Allows(who->role, Role::kIngest))
        return SendError(403, "token '" + who->name + "' has no ingest role", false);
    }
    Lowest().expires_never();
    if constexpr (kTls) {
      if (ingest)
        return StartWsIngest(std::move(stream_), header_->release(), state_, proto->strata_v1);
      std::make_shared<WsSession<TlsStream>>(std::move(stream_), state_)
          ->Run(header_->release(), proto->strata_v1);
    } else {
      if (ingest)
        return StartWsIngest(beast::tcp_stream(stream_.release_socket()), header_->release(),
                             state_, proto->strata_v1);
      std::make_shared<WsSession<beast::tcp_stream>>(beast::tcp_stream(stream_.release_socket()),
                                                     state_)
          ->Run(header_->release(), proto->strata_v1);
    }
  }

  void StartIngest(const HttpRequest& req) {
    auto who = Authenticate(req, state_->context);
    if (!who) return SendError(401, "ingest needs a token with the ingest role", false);
    if (!Allows(who->role, Role::kIngest))
      return SendError(403, "token '" + who->name + "' has no ingest role", false);
    if (header_->content_length().value_or(0) > state_->options.max_ingest_bytes)
      return SendError(413, "log larger than the ingest limit", false);
    // Streamed to a file in the store (never buffered whole), then the same pipeline as
    // `strata ingest`, on the one writer thread.
    std::error_code fec;
    const auto dir = std::filesystem::path(state_->options.store_dir) / "incoming";
    std::filesystem::create_directories(dir, fec);
    path_ = (dir / ("post-" + std::to_string(++state_->uploads) + "-" + std::to_string(::getpid()) +
                    ".slog"))
                .string();
    file_.emplace(std::move(*header_));
    file_->body_limit(state_->options.max_ingest_bytes);
    beast::error_code ec;
    file_->get().body().open(path_.c_str(), beast::file_mode::write, ec);
    if (ec) return SendError(500, "cannot stage the upload: " + ec.message(), false);
    Lowest().expires_after(state_->options.read_timeout);
    if (beast::iequals(req.Header("expect"), "100-continue")) {
      // curl and other uploaders wait for this before sending a large body.
      static const std::string kContinue = "HTTP/1.1 100 Continue\r\n\r\n";
      net::async_write(stream_, net::buffer(kContinue),
                       [self = this->shared_from_this()](beast::error_code ec, size_t) {
                         if (ec) return self->DoClose();
                         self->ReadIngestBody();
                       });
      return;
    }
    ReadIngestBody();
  }

  void ReadIngestBody() {
    http::async_read(
        stream_, buffer_, *file_,
        beast::bind_front_handler(&HttpSession::OnIngestBody, this->shared_from_this()));
  }

  void OnIngestBody(beast::error_code ec, size_t) {
    beast::error_code close_ec;  // not `ec`: the read's error must survive the close
    file_->get().body().file().close(close_ec);
    if (!ec && close_ec) {
      std::filesystem::remove(path_);
      return SendError(500, "cannot stage the upload: " + close_ec.message(), false);
    }
    if (ec == http::error::body_limit) {
      std::filesystem::remove(path_);
      return SendError(413, "log larger than the ingest limit", false);
    }
    if (ec) {
      std::filesystem::remove(path_);
      return DoClose();
    }
    state_->SubmitIngest(path_, [self = this->shared_from_this()](HttpResponse r) {
      net::post(self->stream_.get_executor(),
                [self, r = std::move(r)]() mutable { self->Send(std::move(r)); });
    });
  }

  void SendError(int status, const std::string& message, bool keep_alive) {
    keep_alive_ = keep_alive;
    Send(ErrorResponse(status, message, "unmatched"));
  }

  void Send(HttpResponse r) {
    const bool keep_alive = keep_alive_ && !state_->stopping;
    auto head = std::make_shared<const std::string>(SerializeHead(r, keep_alive));
    if (fill_cache_ && r.status == 200 && keep_alive && r.body &&
        state_->service->latest() == latest_)
      cache_->Put(key_, {head, r.body, r.route});
    fill_cache_ = false;
    WriteResponse(std::move(head), r.body, keep_alive, r.route, r.status);
  }

  /// Writes a serialized head and the body's shared bytes (kept alive by body_bytes_
  /// until the write completes; never copied).
  void WriteResponse(std::shared_ptr<const std::string> head,
                     std::shared_ptr<const std::string> body, bool keep_alive,
                     const std::string& route, int status) {
    head_ = std::move(head);
    body_bytes_ = std::move(body);
    const double s =
        std::chrono::duration<double>(std::chrono::steady_clock::now() - started_).count();
    state_->metrics.RecordRequest(route, status, s, body_bytes_ ? body_bytes_->size() : 0);
    Lowest().expires_after(state_->options.read_timeout);
    const net::const_buffer head_buffer = net::buffer(*head_);
    const net::const_buffer body_buffer =
        body_bytes_ ? net::buffer(*body_bytes_) : net::const_buffer();
    auto done =
        beast::bind_front_handler(&HttpSession::OnWrite, this->shared_from_this(), keep_alive);
    if constexpr (kTls) {
      // Not a std::array: asio's write of one keeps the consumed head as an empty first
      // buffer, and Beast 1.74's flat_stream (under ssl_stream) then writes 0 bytes, which
      // ends the write after the head. And the body split so that the head and the body's
      // start fill the first 16 kB TLS record together (flat_stream flattens only whole
      // buffers): a head in a record of its own waits for the client's delayed ACK.
      constexpr size_t kRecord = 16 * 1024;
      const size_t first = std::min(
          body_buffer.size(), head_buffer.size() < kRecord ? kRecord - head_buffer.size() : 0);
      net::async_write(stream_,
                       beast::buffers_cat(head_buffer, net::buffer(body_buffer.data(), first),
                                          body_buffer + first),
                       std::move(done));
    } else {
      net::async_write(stream_, std::array<net::const_buffer, 2>{head_buffer, body_buffer},
                       std::move(done));
    }
  }

  void OnWrite(bool keep_alive, beast::error_code ec, size_t) {
    body_bytes_.reset();
    if (ec || !keep_alive) return DoClose();
    DoRead();
  }

  void DoClose() {
    if constexpr (kTls) {
      // close_notify, then the socket goes with the session.
      Lowest().expires_after(std::chrono::seconds(5));
      stream_.async_shutdown([self = this->shared_from_this()](beast::error_code) {});
    } else {
      beast::error_code ec;
      stream_.socket().shutdown(tcp::socket::shutdown_send, ec);
    }
  }

  beast::tcp_stream& Lowest() { return beast::get_lowest_layer(stream_); }

  Stream stream_;
  std::shared_ptr<SharedState> state_;
  beast::flat_buffer buffer_;
  std::optional<http::request_parser<http::empty_body>> header_;
  std::optional<http::request_parser<http::string_body>> body_;
  std::optional<http::request_parser<http::file_body>> file_;
  ResponseCache* cache_;                     ///< this event loop's; null: none
  std::string key_;                          ///< the cache key of the request being answered
  bool fill_cache_ = false;                  ///< Send keeps its answer under key_
  std::shared_ptr<const std::string> head_;  ///< shared with the cache; kept until written
  int64_t latest_ = 0;
  std::shared_ptr<const std::string> body_bytes_;
  std::string path_;
  std::chrono::steady_clock::time_point started_{std::chrono::steady_clock::now()};
  bool keep_alive_ = true, first_ = true, idle_ = false;
};

}  // namespace

struct Server::Impl {
  /// One event loop per thread, each run by its own thread: a connection lives on one
  /// loop, so its handlers never run concurrently (the loop is its strand) and the
  /// loop's response cache needs no lock. The first loop also accepts and polls.
  struct Loop {
    net::io_context ioc{1};
    // Keeps the thread in run() until Stop()'s ioc.stop(): an ingest on the writer thread
    // holds no I/O, and its answer is posted back to the session when it is done.
    net::executor_work_guard<net::io_context::executor_type> work{ioc.get_executor()};
    ResponseCache cache{size_t{64} << 20};
  };
  std::vector<std::unique_ptr<Loop>> loops;
  size_t next_loop = 0;
  std::shared_ptr<SharedState> state;
  std::unique_ptr<net::ssl::context> tls;  ///< null: plain HTTP
  std::unique_ptr<tcp::acceptor> acceptor;
  std::unique_ptr<net::steady_timer> poll_timer, accept_retry;
  std::vector<std::thread> threads;
  std::atomic<bool> stopped{false};
  uint16_t port = 0;
  // Slow routes (IsSlowRoute). Last, so that it is joined before anything else goes.
  net::thread_pool slow_pool{2};

  explicit Impl(int n) {
    for (int i = 0; i < std::max(1, n); ++i) loops.push_back(std::make_unique<Loop>());
    acceptor = std::make_unique<tcp::acceptor>(loops[0]->ioc);
    poll_timer = std::make_unique<net::steady_timer>(loops[0]->ioc);
    accept_retry = std::make_unique<net::steady_timer>(loops[0]->ioc);
  }
  ~Impl() {
    // The sockets and timers before their loops.
    acceptor.reset();
    poll_timer.reset();
    accept_retry.reset();
  }

  void Accept() {
    Loop& loop = *loops[next_loop];
    next_loop = (next_loop + 1) % loops.size();
    acceptor->async_accept(loop.ioc, [this, &loop](beast::error_code ec, tcp::socket s) {
      if (!acceptor->is_open() || state->stopping) return;  // closed by Stop()
      if (ec) {
        // Out of file descriptors or a connection reset before accept: try again shortly,
        // never stop accepting.
        accept_retry->expires_after(std::chrono::milliseconds(50));
        accept_retry->async_wait([this](beast::error_code e) {
          if (!e) Accept();
        });
        return;
      }
      if (state->connections.load() >= state->options.max_connections) {
        beast::error_code ignored;
        s.close(ignored);  // over the limit: refused at once
      } else {
        // Answers are whole writes: nothing to gain from Nagle's delay, and a small write
        // (a 304, a TLS record) would wait for the client's delayed ACK.
        beast::error_code ignored;
        s.set_option(tcp::no_delay(true), ignored);
        ++state->connections;
        if (tls)
          std::make_shared<HttpSession<TlsStream>>(std::move(s), *tls, state, &loop.cache)->Run();
        else
          std::make_shared<HttpSession<beast::tcp_stream>>(std::move(s), state, &loop.cache)->Run();
      }
      Accept();
    });
  }

  void Poll() {
    poll_timer->expires_after(state->options.poll_interval);
    poll_timer->async_wait([this](beast::error_code ec) {
      if (ec || state->stopping) return;
      state->PollAndBroadcast();
      Poll();
    });
  }
};

Server::Server(std::shared_ptr<Impl> impl) : impl_(std::move(impl)) {}
Server::~Server() {
  Stop();
  Wait();
}

Result<std::unique_ptr<Server>> Server::Start(const ServerOptions& options) {
  auto state = SharedState::Make(options);
  if (!state) return state.error();
  auto impl = std::make_shared<Impl>(options.threads);
  impl->state = *state;
  impl->state->run_slow = [raw = impl.get()](std::function<void()> job) {
    net::post(raw->slow_pool, std::move(job));
  };
  if (options.tls_cert_file.empty() != options.tls_key_file.empty())
    return MakeError(ErrorCode::kInvalidArgument, "TLS needs both --tls-cert and --tls-key");
  if (!options.tls_cert_file.empty()) {
    impl->tls = std::make_unique<net::ssl::context>(net::ssl::context::tls_server);
    impl->tls->set_options(net::ssl::context::default_workarounds | net::ssl::context::no_sslv2 |
                           net::ssl::context::no_sslv3 | net::ssl::context::no_tlsv1 |
                           net::ssl::context::no_tlsv1_1 | net::ssl::context::single_dh_use);
    beast::error_code tec;
    impl->tls->use_certificate_chain_file(options.tls_cert_file, tec);
    if (tec)
      return MakeError(ErrorCode::kInvalidArgument,
                       "--tls-cert " + options.tls_cert_file + ": " + tec.message());
    impl->tls->use_private_key_file(options.tls_key_file, net::ssl::context::pem, tec);
    if (tec)
      return MakeError(ErrorCode::kInvalidArgument,
                       "--tls-key " + options.tls_key_file + ": " + tec.message());
  }
  const auto colon = options.bind.rfind(':');
  if (colon == std::string::npos)
    return MakeError(ErrorCode::kInvalidArgument, "--bind must be host:port, not " + options.bind);
  beast::error_code ec;
  const auto address = net::ip::make_address(options.bind.substr(0, colon), ec);
  int port = -1;
  try {
    port = std::stoi(options.bind.substr(colon + 1));
  } catch (...) {
  }
  if (ec || port < 0 || port > 65535)
    return MakeError(ErrorCode::kInvalidArgument, "--bind: bad address " + options.bind);
  const tcp::endpoint ep(address, static_cast<uint16_t>(port));
  impl->acceptor->open(ep.protocol(), ec);
  if (!ec) impl->acceptor->set_option(net::socket_base::reuse_address(true), ec);
  if (!ec) impl->acceptor->bind(ep, ec);
  if (!ec) impl->acceptor->listen(net::socket_base::max_listen_connections, ec);
  if (ec)
    return MakeError(ErrorCode::kIo, "cannot listen on " + options.bind + ": " + ec.message());
  impl->port = impl->acceptor->local_endpoint().port();
  impl->Accept();
  impl->Poll();
  for (auto& loop : impl->loops)
    impl->threads.emplace_back([impl, ioc = &loop->ioc] { ioc->run(); });
  return std::unique_ptr<Server>(new Server(impl));
}

uint16_t Server::port() const { return impl_->port; }

void Server::Stop() {
  if (impl_->stopped.exchange(true)) return;
  auto impl = impl_;
  net::post(impl->loops[0]->ioc, [impl] {
    beast::error_code ec;
    impl->acceptor->close(ec);
    impl->poll_timer->cancel();
    impl->accept_retry->cancel();
    impl->state->stopping = true;
    impl->state->CloseAll();  // WebSockets get a close frame
  });
  // In-flight requests and ingests finish; after the grace period the rest is cut off.
  std::thread([impl] {
    // One grace period for everything: queued ingests and in-flight requests.
    const auto deadline = std::chrono::steady_clock::now() + impl->state->options.shutdown_grace;
    impl->state->DrainIngest(impl->state->options.shutdown_grace);
    while (impl->state->connections.load() > 0 && std::chrono::steady_clock::now() < deadline)
      std::this_thread::sleep_for(std::chrono::milliseconds(20));
    for (auto& loop : impl->loops) loop->ioc.stop();
  }).detach();
}

void Server::Wait() {
  for (auto& t : impl_->threads)
    if (t.joinable()) t.join();
}

Result<void> Server::Run(const ServerOptions& options,
                         const std::function<void(uint16_t)>& on_listening) {
  auto server = Start(options);
  if (!server) return server.error();
  if (on_listening) on_listening((*server)->port());
  net::io_context signals_ioc;
  net::signal_set signals(signals_ioc, SIGINT, SIGTERM);
  signals.async_wait([&](beast::error_code, int) { (*server)->Stop(); });
  std::thread waiter([&] { signals_ioc.run(); });
  (*server)->Wait();
  signals_ioc.stop();
  waiter.join();
  return {};
}

}  // namespace strata::server
