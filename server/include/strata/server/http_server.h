/// @file http_server.h
/// @brief `strata serve`: the asynchronous Boost.Beast HTTP + WebSocket server (DESIGN.md
/// section 8), on N threads with one strand per connection, in the shape of Beast's
/// chat-multi example: a listener, HTTP sessions, WebSocket sessions and a shared state
/// that broadcasts each committed version once, serialized, to every subscriber.
///
/// Beast itself stays inside http_server.cpp; this header has none of it.
#pragma once

#include <chrono>
#include <cstdint>
#include <functional>
#include <memory>
#include <string>
#include <vector>

#include "strata/result.h"

namespace strata::server {

struct ServerOptions {
  std::string store_dir;
  std::string bind = "127.0.0.1:8080";  ///< host:port; port 0 picks a free one
  int threads = 2;
  std::string auth_file;   ///< tokens.json (auth.h); "" = reads open, ingest refused
  std::string web_dir;     ///< static web app; "" = none
  std::string public_url;  ///< base of absolute URLs in TileJSON; "" = from an allowed Host
  /// Host header values ("host:port", any case) that absolute URLs may be built from when
  /// `public_url` is empty, besides the loopback names and the bound address at the bound
  /// port; another Host gets URLs at the bound address (127.0.0.1 for a wildcard bind).
  std::vector<std::string> allowed_hosts;
  /// TLS (HTTPS and WSS on the bound port, TLS 1.2 or later): a PEM certificate chain and
  /// its PEM private key, both or neither. "" = plain HTTP.
  std::string tls_cert_file, tls_key_file;
  // Limits (SECURITY.md lists them with their defaults).
  size_t max_header_bytes = 16 * 1024;
  size_t max_body_bytes = 64 * 1024;              ///< any request but an ingest
  uint64_t max_ingest_bytes = uint64_t{8} << 30;  ///< POST /api/v1/ingest
  size_t max_ws_message_bytes = 4096;             ///< client text messages on /ws
  size_t max_ws_ingest_frame_bytes = 64 << 20;    ///< one record on WS /ingest
  size_t ws_queue_messages = 64;  ///< per subscriber; beyond it the queue collapses to a resync
  /// A subscriber whose queue is full while one write has not completed for this long is
  /// dropped (it reads nothing).
  std::chrono::milliseconds ws_stall_timeout{30'000};
  /// SO_SNDBUF of every accepted socket (Linux doubles it and stops autotuning it): the
  /// kernel memory a client that never reads can hold.
  int socket_send_buffer_bytes = 256 * 1024;
  int max_connections = 4096;
  std::chrono::milliseconds read_timeout{30'000};    ///< a request's header and body
  std::chrono::milliseconds idle_timeout{60'000};    ///< keep-alive between requests
  std::chrono::milliseconds poll_interval{10};       ///< checks the store for new versions
  std::chrono::milliseconds shutdown_grace{10'000};  ///< in-flight work on SIGTERM
  /// False with a reason naming the field for a value out of range (Server::Start's).
  bool IsValid(std::string* why) const;
};

/// A running server.
class Server {
 public:
  /// Opens the store, binds and starts the threads. Errors: the store's, kInvalidArgument
  /// (bind address, auth file), kIo (the port is taken).
  static Result<std::unique_ptr<Server>> Start(const ServerOptions& options);
  ~Server();  ///< Stop() and Wait()

  /// The bound port (useful with port 0).
  uint16_t port() const;
  /// Graceful shutdown, from any thread or a signal handler's thread: stop accepting,
  /// finish in-flight requests and ingests, close WebSockets with a close frame.
  void Stop();
  /// Blocks until the server has stopped. Also returns after SIGINT/SIGTERM if
  /// `handle_signals` was given to Run.
  void Wait();
  /// Start + wait for SIGINT/SIGTERM + graceful stop: what `strata serve` does.
  static Result<void> Run(const ServerOptions& options,
                          const std::function<void(uint16_t port)>& on_listening);

 private:
  struct Impl;
  explicit Server(std::shared_ptr<Impl> impl);
  std::shared_ptr<Impl> impl_;
};

}  // namespace strata::server
