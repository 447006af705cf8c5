/// @file watch.h
/// @brief Following a server's changes over `WS /ws` (`strata watch`): subscribe, hand
/// every message to the caller, reconnect with backoff, and catch up on what was missed.
///
/// No version is lost across a disconnect or a `resync`: after (re)subscribing, the
/// versions committed since the last one delivered are read from
/// /api/v1/versions?after=N and /api/v1/versions/{id}/changes and delivered as `version`
/// messages (with "catch_up":true), filtered by the subscription as the server would.
/// Version messages are delivered once each, in id order.
#pragma once

#include <array>
#include <atomic>
#include <chrono>
#include <cstdint>
#include <functional>
#include <memory>
#include <mutex>
#include <nlohmann/json.hpp>
#include <optional>
#include <string>
#include <vector>

#include "strata/client/client.h"
#include "strata/result.h"

namespace strata::client {

struct WatchOptions {
  std::vector<std::string> layers;            ///< empty = every layer
  std::optional<std::array<double, 4>> bbox;  ///< west, south, east, north (degrees)
  std::optional<std::array<int, 2>> zooms;    ///< min, max (inclusive)
  /// Deliver the versions after this id first (0 = from the first); unset = only those
  /// committed after the first connection.
  std::optional<int64_t> since;
  std::chrono::milliseconds backoff_min{250}, backoff_max{30'000};
  /// Without any frame from the server for this long, a ping; without an answer for as
  /// long again, the connection is taken as dead and reopened.
  std::chrono::milliseconds idle_timeout{20'000};
  /// False with a reason naming the field for a value out of range.
  bool IsValid(std::string* why) const;
};

/// What the watcher reports.
struct WatchEvent {
  enum class Kind {
    kConnected,     ///< subscribed (again); `message` is the subscribe sent
    kMessage,       ///< a server message (version, resync, pose, ...) or a catch-up version
    kDisconnected,  ///< the connection ended; `error` says why, `retry_in` when it retries
  };
  Kind kind = Kind::kMessage;
  nlohmann::json message;
  std::string error;
  std::chrono::milliseconds retry_in{0};
};

/// A WebSocket subscriber that reconnects.
class Watcher {
 public:
  Watcher(Endpoint endpoint, ClientOptions options, WatchOptions watch);
  ~Watcher();

  /// Runs until Stop(). Transport failures and 5xx reconnect with exponential backoff
  /// (doubling from backoff_min to backoff_max, with jitter, reset after a connection
  /// that worked); a refusal that retrying cannot mend (401/403, a 4xx, a subscribe the
  /// server rejects) ends Run with that error. Returns ok after Stop().
  Result<void> Run(const std::function<void(const WatchEvent&)>& on_event);
  /// Ends Run from any thread (also from a signal handler's thread), promptly.
  void Stop();

  /// The last version id delivered (0: none yet).
  int64_t last_version() const { return last_version_.load(); }

 private:
  struct Session;
  Endpoint endpoint_;
  ClientOptions options_;
  WatchOptions watch_;
  std::atomic<int64_t> last_version_{0};
  std::atomic<bool> stop_{false};
  std::shared_ptr<Session> session_;  // the open connection, for Stop()
  std::mutex mu_;
};

/// The subscribe message for `watch`.
nlohmann::json SubscribeMessage(const WatchOptions& watch);

}  // namespace strata::client
