/// @file server_state.h
/// @brief Internal: what all connections of a server share (Beast's chat-multi
/// `shared_state`): the tile service, auth, metrics, the WebSocket subscribers, the one
/// ingest writer and the poller that notices committed versions. No Beast in it.
#pragma once

#include <atomic>
#include <condition_variable>
#include <deque>
#include <functional>
#include <map>
#include <memory>
#include <mutex>
#include <thread>

#include "strata/core/ws_messages.h"
#include "strata/server/auth.h"
#include "strata/server/handler.h"
#include "strata/server/http_server.h"
#include "strata/server/metrics.h"
#include "strata/server/request_target.h"
#include "strata/server/tile_service.h"

namespace strata::server {

using ChangedTiles = std::map<std::string, std::vector<TileId>>;

/// A committed version on its way to the subscribers, shared by all of them: its changed
/// tiles, the message for subscribers without a filter, and each filter's message,
/// serialized by the first subscriber with that filter and reused by the others.
class VersionPush {
 public:
  VersionPush(int64_t id, ChangedTiles changed);
  int64_t id() const { return id_; }
  /// The message for `s` (the unfiltered one when `s` wants everything).
  std::shared_ptr<const std::string> MessageFor(const Subscription& s) const;

 private:
  const int64_t id_;
  const ChangedTiles changed_;
  const std::shared_ptr<const std::string> unfiltered_;
  mutable std::mutex mu_;
  mutable std::map<std::string, std::shared_ptr<const std::string>> by_filter_;
};

/// A WebSocket subscriber; every member may be called from any thread (it posts to its
/// own strand).
class Subscriber {
 public:
  virtual ~Subscriber() = default;
  /// A committed version (its message serialized once per distinct filter).
  virtual void SendVersion(std::shared_ptr<const VersionPush> version) = 0;
  virtual void SendText(std::shared_ptr<const std::string> message) = 0;
  /// Sends a close frame.
  virtual void Close() = 0;
};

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

  void Join(std::weak_ptr<Subscriber> s);
  void Leave(Subscriber* s);
  /// Sends `message` to every subscriber (a pose).
  void Broadcast(std::shared_ptr<const std::string> message);
  /// Checks the store for new versions (any process) and pushes each to the subscribers.
  void PollAndBroadcast();
  /// Close frames to every subscriber, and idle HTTP connections closed.
  void CloseAll();
  void Track(Stoppable* c, std::weak_ptr<Stoppable> w);
  void Untrack(Stoppable* c);

  /// Queues the staged log at `path` for the writer thread; `done` gets the response
  /// (versions created, or the error) from that thread. The file is removed afterwards.
  /// `name` is the log's name as the uploader gave it: its versions' provenance, and in
  /// error messages in place of the staging path (which, like the store's path and the
  /// process id, a client is never told).
  void SubmitIngest(const std::string& path, const std::string& name,
                    std::function<void(HttpResponse)> done);
  /// Waits up to `timeout` for queued ingests to finish, then stops the writer.
  void DrainIngest(std::chrono::milliseconds timeout);

 private:
  void IngestLoop();

  std::mutex subs_mu_;
  std::map<Subscriber*, std::weak_ptr<Subscriber>> subs_;
  std::mutex poll_mu_;
  std::mutex conns_mu_;
  std::map<Stoppable*, std::weak_ptr<Stoppable>> conns_;

  std::mutex ingest_mu_;
  std::condition_variable ingest_cv_;
  struct IngestJob {
    std::string path, name;
    std::function<void(HttpResponse)> done;
  };
  std::deque<IngestJob> ingest_queue_;
  bool ingest_busy_ = false, ingest_stop_ = false;
  std::thread ingest_thread_;
};

}  // namespace strata::server
