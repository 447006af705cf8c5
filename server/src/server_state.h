/// @file server_state.h
/// @brief Internal: what all connections of a server share (Beast's chat-multi
/// `shared_state`): the tile service, auth, metrics, the WebSocket subscribers
/// (subscribers.h), the one ingest writer (ingest_writer.h) and the open HTTP
/// connections. No Beast in it.
#pragma once

#include <atomic>
#include <functional>
#include <map>
#include <memory>
#include <mutex>

#include "ingest_writer.h"
#include "strata/core/ws_messages.h"
#include "strata/server/auth.h"
#include "strata/server/handler.h"
#include "strata/server/http_server.h"
#include "strata/server/metrics.h"
#include "strata/server/request_target.h"
#include "strata/server/tile_service.h"
#include "subscribers.h"

namespace strata::server {

/// An HTTP connection, told to close when the server stops if it is between requests.
class Stoppable {
 public:
  virtual ~Stoppable() = default;
  virtual void StopIfIdle() = 0;
};

class SharedState {
 public:
  static Result<std::shared_ptr<SharedState>> Make(const ServerOptions& options);
  ~SharedState();

  ServerOptions options;
  std::unique_ptr<TileService> service;
  Auth auth;
  TicketBook tickets;
  Metrics metrics;
  HandlerContext context;
  std::atomic<int> connections{0};
  std::atomic<bool> stopping{false};
  std::atomic<uint64_t> uploads{0};

  bool ReadsNeedToken() const { return auth.read_access() == ReadAccess::kToken; }

  /// Runs a job off the I/O threads, on the server's pool for slow routes (diffs,
  /// verification), so that they never hold up tile requests. Set by the server.
  std::function<void(std::function<void()>)> run_slow;
  /// Slow requests queued or running; beyond kMaxSlowRequests new ones get a 503.
  std::atomic<int> slow_requests{0};
  static constexpr int kMaxSlowRequests = 64;

  /// The WebSocket subscribers: joined and left by the sessions, told of each version by
  /// the poller and the writer.
  SubscriberSet subscribers{metrics};
  /// The one ingest writer; after each ingest it pushes the new versions at once. Declared
  /// after all it uses (options, metrics, service, subscribers), so that it goes before
  /// them; ~SharedState stops it first anyway.
  IngestWriter writer{options, metrics, [this] { subscribers.PollAndBroadcast(*service); }};

  /// Close frames to every subscriber, and idle HTTP connections closed.
  void CloseAll();
  void Track(Stoppable* c, std::weak_ptr<Stoppable> w);
  void Untrack(Stoppable* c);

 private:
  std::mutex conns_mu_;
  std::map<Stoppable*, std::weak_ptr<Stoppable>> conns_;
};

}  // namespace strata::server
