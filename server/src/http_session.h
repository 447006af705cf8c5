// Internal: one HTTP connection of the server (the Beast part of a request; included
// only by http_server.cpp). Reads a header, resolves it against the route table once,
// then reads its body (a string, or a file for an ingest) and answers, or hands the
// stream to a WebSocket session (Beast's advanced_server_flex example, Boost 1.74).
// Slightly over 400 lines: it is one class, a connection's whole life on its strand
// (read, classify, the response cache, uploads, upgrades, the answer's write), whose
// steps share its state; what needs none of it is in http_framing.h.
#pragma once

#include <algorithm>
#include <boost/asio/dispatch.hpp>
#include <boost/beast/core.hpp>
#include <boost/beast/http.hpp>
#include <boost/beast/ssl.hpp>
#include <boost/beast/websocket.hpp>
#include <boost/beast/websocket/ssl.hpp>
#include <filesystem>
#include <optional>
#include <utility>
#include <vector>

#include "http_framing.h"
#include "response_cache.h"
#include "server_state.h"
#include "strata/server/route_table.h"
#include "ws_ingest.h"
#include "ws_session.h"

namespace strata::server::http_session {

namespace beast = boost::beast;
namespace http = beast::http;
namespace websocket = beast::websocket;
namespace net = boost::asio;
using tcp = net::ip::tcp;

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
    // An upload cut off (the client left, the server stopped) leaves no staged file.
    if (!path_.empty() && !submitted_) {
      std::error_code ec;
      std::filesystem::remove(path_, ec);
    }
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
    if (auto refused = CheckFraming(h)) return SendError(refused->first, refused->second, false);
    if (TryCached(h)) return;
    // The one classification of the request: its decoded target against the route
    // table, which says how its body is read, on which thread it is answered, whether
    // its answer may be cached.
    request_ = ToRequest(h.base());
    resolution_ = Resolve(request_.method, request_.target, !state_->options.web_dir.empty());
    const Route* route = resolution_.route;
    if (websocket::is_upgrade(h)) {
      if (resolution_.kind == Resolution::Kind::kBadTarget)
        return SendError(400, resolution_.error, false);
      if (!route || route->body != BodyKind::kWebSocket)
        return SendError(404, "WebSockets are served on /ws and /ingest", false);
      return Upgrade(*route);
    }
    if (route && route->body == BodyKind::kUpload) return StartIngest(request_);
    fill_cache_ = fill_cache_ && route && route->cacheable;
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
    if (IsMalformedBody(ec)) return SendError(400, "malformed body: " + ec.message(), false);
    if (ec) return DoClose();
    const Route* route = resolution_.route;
    // A request the route's access refuses is answered here (401), never queued for the
    // pool: anonymous floods of a slow route on a token server take no slot.
    if (!route || !route->slow || !state_->run_slow ||
        AccessRefusal(*route, request_, state_->context))
      return Send(Answer(request_, resolution_, state_->context));
    // Seconds of work (reconstructing two versions for a diff, hashing every row): on
    // the pool, the answer posted back to this connection's strand. The connection reads
    // nothing more meanwhile, so pipelined answers stay in order.
    if (state_->slow_requests.fetch_add(1) >= SharedState::kMaxSlowRequests) {
      --state_->slow_requests;
      return Send(
          ErrorResponse(503, "too many diff and verify requests in progress; retry later", "busy"));
    }
    state_->metrics.AddSlowRequests(1);
    state_->run_slow([self = this->shared_from_this()] {
      HttpResponse r = Answer(self->request_, self->resolution_, self->state_->context);
      --self->state_->slow_requests;
      self->state_->metrics.AddSlowRequests(-1);
      net::post(self->stream_.get_executor(),
                [self, r = std::move(r)]() mutable { self->Send(std::move(r)); });
    });
  }

  /// A cached answer for a bodyless GET, written at once; false (and the key noted for
  /// Send to fill, if the route turns out cacheable) if there is none. The key is the raw
  /// target: only answers of cacheable routes are ever put in, so a hit needs no route.
  bool TryCached(const http::request_header<>& h) {
    fill_cache_ = false;
    const std::string_view target(h.target().data(), h.target().size());
    if (!cache_ || h.method() != http::verb::get || !keep_alive_ ||
        h.count(http::field::if_none_match) || h.count(http::field::content_length) ||
        h.count(http::field::transfer_encoding) || h.count(http::field::upgrade) ||
        state_->ReadsNeedToken())
      return false;
    const auto ae = h.find(http::field::accept_encoding);
    std::string accept = ae == h.end() ? std::string() : std::string(ae->value());
    for (char& ch : accept) ch = static_cast<char>(std::tolower(static_cast<unsigned char>(ch)));
    const bool gzip = accept.find("gzip") != std::string::npos;  // as AcceptsGzip decides
    latest_ = state_->service->latest();
    key_.assign(target.data(), target.size());
    key_ += gzip ? "\n1\n" : "\n0\n";
    key_ += std::to_string(latest_);
    const ResponseCache::Entry* hit = cache_->Find(key_);
    if (!hit) {
      fill_cache_ = true;  // Send keeps the answer under key_ if the route is cacheable
      return false;
    }
    header_.reset();
    WriteResponse(hit->head, hit->body, true, hit->route, 200);
    return true;
  }

  void Upgrade(const Route& route) {
    const HttpRequest& req = request_;
    auto proto = ParseWsProtocols(req.Header("sec-websocket-protocol"));
    if (!proto) return SendError(400, proto.error().message, false);
    const bool ingest = route.access == Access::kIngest;
    if (proto->token && !proto->strata_v1)
      return SendError(400, "a bearer subprotocol needs strata.v1 offered too", false);
    if (state_->ReadsNeedToken() || route.access != Access::kRead) {
      std::optional<Principal> who = Authenticate(req, state_->context);  // a logger's header
      if (!who && proto->token) who = state_->auth.Authorize(*proto->token);
      if (!who) {
        if (auto t = resolution_.target.Get("ticket")) who = state_->tickets.Redeem(*t);
      }
      if (!who)
        return SendError(401, "a token (subprotocol bearer.<token>) or a ticket is needed", false);
      if (ingest && !Allows(who->role, Role::kIngest))
        return SendError(403, "token '" + who->name + "' has no ingest role", false);
    }
    std::string log_name;
    if (ingest) {
      auto name = UploadName(resolution_.target, ++state_->uploads);
      if (!name) return SendError(400, name.error().message, false);
      log_name = std::move(*name);
    }
    Lowest().expires_never();
    if constexpr (kTls) {
      if (ingest)
        return StartWsIngest(std::move(stream_), header_->release(), state_, proto->strata_v1,
                             std::move(log_name));
      std::make_shared<WsSession<TlsStream>>(std::move(stream_), state_)
          ->Run(header_->release(), proto->strata_v1);
    } else {
      if (ingest)
        return StartWsIngest(beast::tcp_stream(stream_.release_socket()), header_->release(),
                             state_, proto->strata_v1, std::move(log_name));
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
    const uint64_t upload = ++state_->uploads;  // one number for the name and the file
    auto name = UploadName(resolution_.target, upload);
    if (!name) return SendError(400, name.error().message, false);
    upload_name_ = std::move(*name);
    // Streamed to a file in the store (never buffered whole), then the same pipeline as
    // `strata ingest`, on the one writer thread. A client is told neither the staging
    // path nor the store's: a store the server cannot write is 503, ingest unavailable.
    std::error_code fec;
    const auto dir = std::filesystem::path(state_->options.store_dir) / "incoming";
    std::filesystem::create_directories(dir, fec);
    if (fec)
      return SendError(
          503, "this server cannot stage uploads (" + fec.message() + "): ingest is unavailable",
          false);
    const std::string path =
        (dir / ("post-" + std::to_string(upload) + "-" + std::to_string(::getpid()) + ".slog"))
            .string();
    file_.emplace(std::move(*header_));
    file_->body_limit(state_->options.max_ingest_bytes);
    beast::error_code ec;
    file_->get().body().open(path.c_str(), beast::file_mode::write, ec);
    if (ec)
      return SendError(
          503, "this server cannot stage uploads (" + ec.message() + "): ingest is unavailable",
          false);
    path_ = path;
    submitted_ = false;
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

  /// An upload is read a piece at a time, each with its own read_timeout: a slow link
  /// that keeps sending is never cut (a 6 MB log at 150 kB/s was closed at 30 s), one
  /// that stops is.
  void ReadIngestBody() {
    Lowest().expires_after(state_->options.read_timeout);
    http::async_read_some(
        stream_, buffer_, *file_,
        beast::bind_front_handler(&HttpSession::OnIngestPiece, this->shared_from_this()));
  }

  void OnIngestPiece(beast::error_code ec, size_t bytes) {
    if (!ec && !file_->is_done()) return ReadIngestBody();
    OnIngestBody(ec, bytes);
  }

  void OnIngestBody(beast::error_code ec, size_t) {
    beast::error_code close_ec;  // not `ec`: the read's error must survive the close
    file_->get().body().file().close(close_ec);
    std::error_code fec;  // a failed unlink (a read-only disk) must not throw out of here
    if (!ec && close_ec) {
      std::filesystem::remove(path_, fec);
      return SendError(500, "cannot stage the upload: " + close_ec.message(), false);
    }
    if (ec == http::error::body_limit) {
      std::filesystem::remove(path_, fec);
      return SendError(413, "log larger than the ingest limit", false);
    }
    if (ec) std::filesystem::remove(path_, fec);
    if (IsMalformedBody(ec)) return SendError(400, "malformed body: " + ec.message(), false);
    if (IsStagingFailure(ec))  // the disk, not the client: a file-size limit, a full disk
      return SendError(507, "the server could not stage the upload: " + ec.message(), false);
    if (ec) return DoClose();
    submitted_ = true;  // the writer thread removes the file
    state_->writer.Submit(path_, upload_name_, [self = this->shared_from_this()](HttpResponse r) {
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
  std::string path_;         ///< the staged upload; removed with the session unless submitted
  std::string upload_name_;  ///< the log's name for its provenance (UploadName)
  bool submitted_ = false;
  HttpRequest request_;    ///< the request being answered
  Resolution resolution_;  ///< its route (route_table.h)
  std::chrono::steady_clock::time_point started_{std::chrono::steady_clock::now()};
  bool keep_alive_ = true, first_ = true, idle_ = false;
};

}  // namespace strata::server::http_session
