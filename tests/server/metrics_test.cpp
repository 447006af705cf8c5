// Prometheus text: parsed line by line, the expected series with the right values,
// cumulative buckets, HELP/TYPE once per family, bounded label cardinality.
#include "strata/server/metrics.h"

#include <gtest/gtest.h>

#include <cmath>
#include <limits>
#include <map>
#include <regex>
#include <sstream>
#include <thread>
#include <vector>

namespace strata::server {
namespace {

struct Exposition {
  std::map<std::string, std::string> types;  // family -> counter | gauge | histogram
  std::map<std::string, int> helps;
  std::vector<std::pair<std::string, double>> samples;  // "name{labels}" -> value, in order

  double Value(const std::string& series) const {
    for (const auto& [s, v] : samples) {
      if (s == series) return v;
    }
    ADD_FAILURE() << "no series " << series;
    return -1;
  }
  bool Has(const std::string& series) const {
    for (const auto& [s, v] : samples) {
      if (s == series) return true;
    }
    return false;
  }
};

// Parses the exposition format 0.0.4 strictly enough that a malformed line fails.
Exposition Parse(const std::string& text) {
  Exposition e;
  EXPECT_FALSE(text.empty());
  EXPECT_EQ(text.back(), '\n');
  std::istringstream in(text);
  std::string line;
  const std::regex help(R"(# HELP ([a-zA-Z_:][a-zA-Z0-9_:]*) .+)");
  const std::regex type(R"(# TYPE ([a-zA-Z_:][a-zA-Z0-9_:]*) (counter|gauge|histogram))");
  const std::regex sample(
      R"(([a-zA-Z_:][a-zA-Z0-9_:]*(\{([a-zA-Z_][a-zA-Z0-9_]*="([^"\\\n]|\\[\\"n])*",?)*\})?) ([-+0-9.eE]+|NaN|\+Inf|-Inf))");
  std::smatch m;
  while (std::getline(in, line)) {
    if (std::regex_match(line, m, help)) {
      ++e.helps[m[1]];
    } else if (std::regex_match(line, m, type)) {
      EXPECT_FALSE(e.types.count(m[1])) << "TYPE twice: " << line;
      e.types[m[1]] = m[2];
    } else if (std::regex_match(line, m, sample)) {
      const std::string series = m[1];
      e.samples.emplace_back(series, std::stod(m[m.size() - 1]));
      // Every sample belongs to a family declared above it.
      std::string family = series.substr(0, series.find('{'));
      for (const char* suffix : {"_bucket", "_sum", "_count"}) {
        if (!e.types.count(family) && family.ends_with(suffix)) {
          family.resize(family.size() - std::string_view(suffix).size());
        }
      }
      EXPECT_TRUE(e.types.count(family)) << "no TYPE before " << line;
    } else {
      ADD_FAILURE() << "malformed line: " << line;
    }
  }
  for (const auto& [family, n] : e.helps) EXPECT_EQ(n, 1) << family;
  return e;
}

TEST(Metrics, EmptyRegistryIsValid) {
  Metrics m;
  const Exposition e = Parse(m.Text());
  EXPECT_EQ(e.types.at("strata_http_requests_total"), "counter");
  EXPECT_EQ(e.types.at("strata_http_request_duration_seconds"), "histogram");
  EXPECT_EQ(e.types.at("strata_ws_clients"), "gauge");
  EXPECT_EQ(e.Value("strata_ws_clients"), 0);
  EXPECT_EQ(e.Value("strata_ingest_lag_seconds"), 0);
  EXPECT_EQ(e.Value("strata_ingests_pending"), 0);
  EXPECT_EQ(e.Value("strata_slow_requests"), 0);
}

TEST(Metrics, RequestsLatencyAndBytes) {
  Metrics m;
  const std::string dem = "/tiles/dem/{z}/{x}/{y}";
  m.RecordRequest(dem, 200, 0.0005, 1000);
  m.RecordRequest(dem, 200, 0.003, 2000);
  m.RecordRequest(dem, 304, 0.003, 0);
  m.RecordRequest(dem, 404, 0.2, 50);
  m.RecordRequest(dem, 200, 60, 10);           // above every finite bucket
  m.RecordRequest("/healthz", 200, 0.001, 2);  // exactly on a bound: le is inclusive
  m.RecordRequest("/healthz", 42, -1, 0);      // bad status and time still counted
  const Exposition e = Parse(m.Text());

  const std::string r = "route=\"" + dem + "\"";
  EXPECT_EQ(e.Value("strata_http_requests_total{" + r + ",status=\"200\"}"), 3);
  EXPECT_EQ(e.Value("strata_http_requests_total{" + r + ",status=\"304\"}"), 1);
  EXPECT_EQ(e.Value("strata_http_requests_total{" + r + ",status=\"404\"}"), 1);
  EXPECT_EQ(e.Value("strata_http_requests_total{route=\"/healthz\",status=\"invalid\"}"), 1);
  EXPECT_EQ(e.Value("strata_http_response_bytes_total{" + r + "}"), 3060);

  const std::string b = "strata_http_request_duration_seconds_bucket{" + r + ",le=";
  EXPECT_EQ(e.Value(b + "\"0.001\"}"), 1);
  EXPECT_EQ(e.Value(b + "\"0.0025\"}"), 1);
  EXPECT_EQ(e.Value(b + "\"0.005\"}"), 3);
  EXPECT_EQ(e.Value(b + "\"0.25\"}"), 4);
  EXPECT_EQ(e.Value(b + "\"10\"}"), 4);
  EXPECT_EQ(e.Value(b + "\"+Inf\"}"), 5);
  EXPECT_EQ(e.Value("strata_http_request_duration_seconds_count{" + r + "}"), 5);
  EXPECT_NEAR(e.Value("strata_http_request_duration_seconds_sum{" + r + "}"), 60.2065, 1e-9);
  EXPECT_EQ(e.Value("strata_http_request_duration_seconds_bucket{route=\"/healthz\",le=\"0.001\"}"),
            2);

  // Buckets: one per bound plus +Inf, in increasing le, cumulative (monotone), the last
  // equal to _count.
  for (const std::string& route : {r, std::string("route=\"/healthz\"")}) {
    const std::string prefix = "strata_http_request_duration_seconds_bucket{" + route + ",le=\"";
    std::vector<double> les, counts;
    for (const auto& [s, v] : e.samples) {
      if (!s.starts_with(prefix)) continue;
      const std::string le = s.substr(prefix.size(), s.size() - prefix.size() - 2);
      les.push_back(le == "+Inf" ? std::numeric_limits<double>::infinity() : std::stod(le));
      counts.push_back(v);
    }
    ASSERT_EQ(les.size(), kLatencyBuckets_s.size() + 1);
    for (std::size_t i = 1; i < les.size(); ++i) {
      EXPECT_LT(les[i - 1], les[i]);
      EXPECT_LE(counts[i - 1], counts[i]);
    }
    EXPECT_EQ(counts.back(), e.Value("strata_http_request_duration_seconds_count{" + route + "}"));
  }
}

TEST(Metrics, GaugesAndCounters) {
  Metrics m;
  m.SetWsClients(7);
  m.SetWsClients(3);
  m.SetIngestLag(1.5);
  m.IncWsMessages("version");
  m.IncWsMessages("version");
  m.IncWsMessages("pose");
  m.IncIngest("ok", 100);
  m.IncIngest("corrupt");
  m.AddPendingIngests(1);
  m.AddPendingIngests(1);
  m.AddPendingIngests(-1);
  m.AddSlowRequests(1);
  m.AddSlowRequests(1);
  m.AddSlowRequests(-1);
  m.AddSlowRequests(1);
  const Exposition e = Parse(m.Text());
  EXPECT_EQ(e.Value("strata_slow_requests"), 2);
  EXPECT_EQ(e.types.at("strata_slow_requests"), "gauge");
  EXPECT_EQ(e.Value("strata_ingests_pending"), 1);
  EXPECT_EQ(e.types.at("strata_ingests_pending"), "gauge");
  EXPECT_EQ(e.Value("strata_ws_clients"), 3);
  EXPECT_EQ(e.Value("strata_ingest_lag_seconds"), 1.5);
  EXPECT_EQ(e.Value("strata_ws_messages_total{type=\"version\"}"), 2);
  EXPECT_EQ(e.Value("strata_ws_messages_total{type=\"pose\"}"), 1);
  EXPECT_EQ(e.Value("strata_ingest_records_total{result=\"ok\"}"), 100);
  EXPECT_EQ(e.Value("strata_ingest_records_total{result=\"corrupt\"}"), 1);
  EXPECT_EQ(e.types.at("strata_ingest_lag_seconds"), "gauge");
  EXPECT_EQ(e.types.at("strata_ws_messages_total"), "counter");
}

TEST(Metrics, LabelsEscapedAndBounded) {
  Metrics m;
  m.RecordRequest("a\"b\\c\nd", 200, 0.01, 1);
  for (std::size_t i = 0; i < kMaxLabelValues + 10; ++i) {
    m.RecordRequest("/r" + std::to_string(i), 200, 0.01, 1);
  }
  const Exposition e = Parse(m.Text());
  EXPECT_TRUE(e.Has(R"(strata_http_requests_total{route="a\"b\\c\nd",status="200"})"));
  EXPECT_EQ(e.Value(R"(strata_http_requests_total{route="other",status="200"})"), 11);
  int routes = 0;
  for (const auto& [s, v] : e.samples) routes += s.starts_with("strata_http_response_bytes_total{");
  EXPECT_EQ(routes, static_cast<int>(kMaxLabelValues) + 1);  // the cap plus "other"
}

TEST(Metrics, ConcurrentRecordsAllCounted) {
  Metrics m;
  std::vector<std::thread> threads;
  for (int t = 0; t < 4; ++t) {
    threads.emplace_back([&] {
      for (int i = 0; i < 1000; ++i) m.RecordRequest("/healthz", 200, 0.0001, 1);
    });
  }
  for (int i = 0; i < 20; ++i) Parse(m.Text());  // scrapes while recording
  for (auto& th : threads) th.join();
  const Exposition e = Parse(m.Text());
  EXPECT_EQ(e.Value(R"(strata_http_requests_total{route="/healthz",status="200"})"), 4000);
  EXPECT_EQ(e.Value(R"(strata_http_response_bytes_total{route="/healthz"})"), 4000);
}

}  // namespace
}  // namespace strata::server
