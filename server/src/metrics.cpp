#include "strata/server/metrics.h"

#include <charconv>
#include <cmath>

namespace strata::server {
namespace {

// A sample value as the exposition format spells it: Go float syntax, NaN, +Inf, -Inf.
std::string FormatDouble(double v) {
  if (std::isnan(v)) return "NaN";
  if (std::isinf(v)) return v > 0 ? "+Inf" : "-Inf";
  char buf[32];
  const auto [end, ec] = std::to_chars(buf, buf + sizeof buf, v);  // shortest round trip
  return ec == std::errc() ? std::string(buf, end) : "NaN";
}

// Label values escape backslash, double quote and newline (exposition format 0.0.4).
std::string Escape(std::string_view v) {
  std::string out;
  out.reserve(v.size());
  for (char c : v) {
    if (c == '\\') {
      out += "\\\\";
    } else if (c == '"') {
      out += "\\\"";
    } else if (c == '\n') {
      out += "\\n";
    } else {
      out.push_back(c);
    }
  }
  return out;
}

void Family(std::string& out, const char* name, const char* type, const char* help) {
  out += "# HELP ";
  out += name;
  out += ' ';
  out += help;
  out += "\n# TYPE ";
  out += name;
  out += ' ';
  out += type;
  out += '\n';
}

// The map entry for `key`, or for "other" once the map holds kMaxLabelValues keys.
template <class Map>
typename Map::mapped_type& Bounded(Map& map, std::string_view key) {
  if (auto it = map.find(key); it != map.end()) return it->second;
  if (map.size() >= kMaxLabelValues) return map["other"];
  return map[std::string(key)];
}

void CounterFamily(std::string& out, const char* name, const char* label, const char* help,
                   const std::map<std::string, uint64_t, std::less<>>& counters) {
  Family(out, name, "counter", help);
  for (const auto& [value, n] : counters) {
    out +=
        std::string(name) + "{" + label + "=\"" + Escape(value) + "\"} " + std::to_string(n) + "\n";
  }
}

}  // namespace

void Metrics::RecordRequest(std::string_view route, int status, double seconds,
                            uint64_t bytes_out) {
  if (!(seconds >= 0)) seconds = 0;  // also NaN
  if (status < 100 || status > 599) status = 0;
  // Buckets are non-cumulative here and summed in Text(), so a request touches one.
  std::size_t bucket = 0;
  while (bucket < kLatencyBuckets_s.size() && seconds > kLatencyBuckets_s[bucket]) ++bucket;
  std::lock_guard lock(mutex_);
  Route& r = Bounded(routes_, route);
  ++r.by_status[status];
  ++r.buckets[bucket];
  if (std::isfinite(seconds)) r.sum_s += seconds;
  ++r.count;
  r.bytes += bytes_out;
}

void Metrics::SetWsClients(int64_t n) {
  std::lock_guard lock(mutex_);
  ws_clients_ = n;
}

void Metrics::IncWsMessages(std::string_view type) {
  std::lock_guard lock(mutex_);
  ++Bounded(ws_messages_, type);
}

void Metrics::IncIngest(std::string_view result, uint64_t n) {
  std::lock_guard lock(mutex_);
  Bounded(ingest_, result) += n;
}

void Metrics::SetIngestLag(double seconds) {
  std::lock_guard lock(mutex_);
  ingest_lag_s_ = seconds;
}

void Metrics::AddPendingIngests(int64_t delta) {
  std::lock_guard lock(mutex_);
  ingests_pending_ += delta;
}

void Metrics::AddSlowRequests(int64_t delta) {
  std::lock_guard lock(mutex_);
  slow_requests_ += delta;
  if (delta > 0) slow_requests_total_ += static_cast<uint64_t>(delta);
}

std::string Metrics::Text() const {
  std::lock_guard lock(mutex_);
  std::string out;
  out.reserve(1024 + routes_.size() * 2048);

  Family(out, "strata_http_requests_total", "counter",
         "HTTP responses by route template and status.");
  for (const auto& [route, r] : routes_) {
    for (const auto& [status, n] : r.by_status) {
      out += "strata_http_requests_total{route=\"" + Escape(route) + "\",status=\"" +
             (status == 0 ? std::string("invalid") : std::to_string(status)) + "\"} " +
             std::to_string(n) + "\n";
    }
  }

  Family(out, "strata_http_request_duration_seconds", "histogram",
         "HTTP request latency by route template, seconds.");
  for (const auto& [route, r] : routes_) {
    const std::string prefix = "strata_http_request_duration_seconds";
    const std::string label = "route=\"" + Escape(route) + "\"";
    uint64_t cumulative = 0;
    for (std::size_t i = 0; i <= kLatencyBuckets_s.size(); ++i) {
      cumulative += r.buckets[i];
      const std::string le =
          i < kLatencyBuckets_s.size() ? FormatDouble(kLatencyBuckets_s[i]) : "+Inf";
      out +=
          prefix + "_bucket{" + label + ",le=\"" + le + "\"} " + std::to_string(cumulative) + "\n";
    }
    out += prefix + "_sum{" + label + "} " + FormatDouble(r.sum_s) + "\n";
    out += prefix + "_count{" + label + "} " + std::to_string(r.count) + "\n";
  }

  Family(out, "strata_http_response_bytes_total", "counter",
         "HTTP response bytes written by route template.");
  for (const auto& [route, r] : routes_) {
    out += "strata_http_response_bytes_total{route=\"" + Escape(route) + "\"} " +
           std::to_string(r.bytes) + "\n";
  }

  Family(out, "strata_ws_clients", "gauge", "Open WebSocket /ws connections.");
  out += "strata_ws_clients " + std::to_string(ws_clients_) + "\n";
  CounterFamily(out, "strata_ws_messages_total", "type", "WebSocket messages sent by type.",
                ws_messages_);
  CounterFamily(out, "strata_ingest_records_total", "result", "Ingested records by result.",
                ingest_);
  Family(out, "strata_ingest_lag_seconds", "gauge",
         "Now minus the data time of the newest committed record, seconds.");
  out += "strata_ingest_lag_seconds " + FormatDouble(ingest_lag_s_) + "\n";
  Family(out, "strata_ingests_pending", "gauge",
         "POSTed logs accepted and not yet answered (queued or being ingested).");
  out += "strata_ingests_pending " + std::to_string(ingests_pending_) + "\n";
  Family(out, "strata_slow_requests", "gauge",
         "Diff and verify requests taken on and not yet answered.");
  out += "strata_slow_requests " + std::to_string(slow_requests_) + "\n";
  Family(out, "strata_slow_requests_total", "counter",
         "Requests of slow routes (diff, diff tiles, verify) taken on for the worker pool.");
  out += "strata_slow_requests_total " + std::to_string(slow_requests_total_) + "\n";
  return out;
}

}  // namespace strata::server
