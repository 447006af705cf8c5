/// @file subscribers.h
/// @brief Internal: the WebSocket subscribers of a server (Beast's chat-multi
/// `shared_state`, its set of sessions): who is subscribed, the pose broadcast, and the
/// push of each committed version. No Beast in it.
#pragma once

#include <cstdint>
#include <map>
#include <memory>
#include <mutex>
#include <string>
#include <vector>

#include "strata/core/ws_messages.h"
#include "strata/server/metrics.h"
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

/// The set of WebSocket subscribers, each held weakly (a session leaves when its socket
/// ends). Every member may be called from any thread: the set has its own lock, and
/// messages are sent without it held, to a copy of the set.
class SubscriberSet {
 public:
  /// `metrics` (the subscriber count, the version messages, the ingest lag) must outlive
  /// the set.
  explicit SubscriberSet(Metrics& metrics) : metrics_(metrics) {}

  void Join(std::weak_ptr<Subscriber> s);
  void Leave(Subscriber* s);
  /// Sends `message` to every subscriber (a pose).
  void Broadcast(std::shared_ptr<const std::string> message);
  /// Checks `service` for new versions (any process) and pushes each to the subscribers.
  /// One call at a time (the poller and the ingest writer both call it).
  void PollAndBroadcast(TileService& service);
  /// A close frame to every subscriber.
  void CloseAll();

 private:
  /// The subscribers as they are now, to send to without the lock.
  std::vector<std::weak_ptr<Subscriber>> Snapshot();

  Metrics& metrics_;
  std::mutex mu_;
  std::map<Subscriber*, std::weak_ptr<Subscriber>> subs_;
  std::mutex poll_mu_;
};

}  // namespace strata::server
