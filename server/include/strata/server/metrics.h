/// @file metrics.h
/// @brief The server's Prometheus metrics, rendered in the text exposition format 0.0.4
/// (https://prometheus.io/docs/instrumenting/exposition_formats/).
///
/// Series (all names start with strata_):
///   - strata_http_requests_total{route,status}            counter
///   - strata_http_request_duration_seconds{route}         histogram (kLatencyBuckets_s)
///   - strata_http_response_bytes_total{route}             counter
///   - strata_ws_clients                                   gauge
///   - strata_ws_messages_total{type}                      counter (messages sent; type
///                                                         "dropped": subscribers dropped
///                                                         for reading nothing)
///   - strata_ingest_records_total{result}                 counter
///   - strata_ingest_lag_seconds                           gauge
///   - strata_ingests_pending                              gauge (POSTed logs queued or
///                                                         being ingested)
///   - strata_slow_requests                                gauge (diff and verify
///                                                         requests being worked on)
///   - strata_slow_requests_total                          counter (requests of slow
///                                                         routes taken on for the pool)
///
/// Labels must have bounded cardinality: `route` is a route template such as
/// "/tiles/dem/{z}/{x}/{y}" (never a raw path; unmatched requests use a fixed label
/// such as "unmatched"), `type` and `result` come from short fixed lists. As a guard,
/// each label beyond kMaxLabelValues distinct values is counted as "other".
#pragma once

#include <array>
#include <cstdint>
#include <map>
#include <mutex>
#include <string>
#include <string_view>

namespace strata::server {

/// Content-Type of Metrics::Text().
inline constexpr std::string_view kMetricsContentType = "text/plain; version=0.0.4; charset=utf-8";

/// Upper bounds of the latency histogram buckets, seconds (+Inf is implicit).
inline constexpr std::array<double, 12> kLatencyBuckets_s = {
    0.001, 0.0025, 0.005, 0.01, 0.025, 0.05, 0.1, 0.25, 0.5, 1.0, 2.5, 10.0};

/// Most distinct values per label (route, type, result); further values become "other".
inline constexpr std::size_t kMaxLabelValues = 64;

/// Thread-safe registry: every member takes one mutex for a few map look-ups (no
/// allocation once a series exists), so it is cheap enough for every request.
class Metrics {
 public:
  /// Counts one HTTP response.
  /// @param route the route template (bounded set, see the file comment)
  /// @param status the HTTP status; values outside 100..599 are counted as "invalid"
  /// @param seconds time from the request's arrival to the response's last byte
  ///   (negative or NaN counts as 0)
  /// @param bytes_out response bytes written (body and headers, or body only: be
  ///   consistent)
  void RecordRequest(std::string_view route, int status, double seconds, uint64_t bytes_out);
  /// Sets the number of open WebSocket /ws connections.
  void SetWsClients(int64_t n);
  /// Counts one WebSocket message sent, by its "type" ("version", "resync", "pose").
  void IncWsMessages(std::string_view type);
  /// Counts ingested records by result ("ok", "corrupt", "rejected", ...).
  void IncIngest(std::string_view result, uint64_t n = 1);
  /// Sets the ingest lag: now minus the data time of the newest committed record,
  /// seconds.
  void SetIngestLag(double seconds);
  /// Counts a POSTed log accepted for ingest (+1) or answered (-1).
  void AddPendingIngests(int64_t delta);
  /// Counts a diff or verify request taken on for the pool (+1) or done (-1).
  void AddSlowRequests(int64_t delta);

  /// All series in the exposition format, each family with # HELP and # TYPE lines,
  /// label values escaped, series sorted by label.
  std::string Text() const;

 private:
  struct Route {
    std::map<int, uint64_t> by_status;                             // 0 = invalid status
    std::array<uint64_t, kLatencyBuckets_s.size() + 1> buckets{};  // not cumulative; last +Inf
    double sum_s = 0;
    uint64_t count = 0;
    uint64_t bytes = 0;
  };
  using Counters = std::map<std::string, uint64_t, std::less<>>;

  mutable std::mutex mutex_;
  std::map<std::string, Route, std::less<>> routes_;  // guarded by mutex_
  Counters ws_messages_, ingest_;                     // guarded by mutex_
  int64_t ws_clients_ = 0;                            // guarded by mutex_
  double ingest_lag_s_ = 0;                           // guarded by mutex_
  int64_t ingests_pending_ = 0;                       // guarded by mutex_
  int64_t slow_requests_ = 0;                         // guarded by mutex_
  uint64_t slow_requests_total_ = 0;                  // guarded by mutex_
};

}  // namespace strata::server
