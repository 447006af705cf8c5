// ws_bench: push latency and per-subscriber memory of `strata serve`'s WebSocket /ws, with
// optional HTTP tile load. A client only: it talks to a running server.
//   ws_bench --url http://127.0.0.1:PORT --subscribers N [--server-pid PID] [--seconds S]
//            [--versions K] [--load-connections C] [--tiles FILE] [--threads T]
//            [--layers dem,mesh] [--connect-concurrency M] [--drain-seconds D] [--ready-file F]
// 1. Raises RLIMIT_NOFILE to its hard limit, then opens N WebSocket subscribers to /ws
//    (subprotocol strata.v1; one io_context on T threads, at most M handshakes in flight),
//    each sending {"type":"subscribe","layers":[...]}. Reports the connect time and the
//    server's VmRSS (/proc/PID/status) before and after, one second after the last
//    subscribe: (after - before) / connected is the server's memory per idle subscriber.
// 2. With C > 0, C keep-alive HTTP connections fetch random DEM tiles during the whole
//    measurement (uniform over the TileJSON bounds at maxzoom, or the paths listed in FILE).
// 3. Every `version` message is stamped on receipt with the system clock; that version's
//    commit_time_s (fetched once per id from /api/v1/versions/{id}) is subtracted: the push
//    latency, summarized per version (p50/p95/max over the subscribers that got it, how many
//    did) and over all. Resyncs, duplicate or out-of-order versions, tiles of a layer not
//    subscribed to and connections the server closed are counted.
// 4. Stops after S seconds, after K distinct versions (then waits up to D seconds for every
//    open subscriber to have the last one), or on SIGINT/SIGTERM; closes every WebSocket with
//    a close frame and prints one JSON summary line on stdout (progress goes to stderr).
// commit_time_s is stamped by the ingest before the version's products are built and its
// transaction commits, so the latency includes that much of the commit, plus the server's
// poll interval (10 ms) when the version comes from another process.
#include <sys/resource.h>
#include <unistd.h>

#include <algorithm>
#include <atomic>
#include <boost/asio/ip/tcp.hpp>
#include <boost/asio/signal_set.hpp>
#include <boost/asio/steady_timer.hpp>
#include <boost/asio/strand.hpp>
#include <boost/beast/core.hpp>
#include <boost/beast/http.hpp>
#include <boost/beast/websocket.hpp>
#include <charconv>
#include <chrono>
#include <cmath>
#include <condition_variable>
#include <cstdio>
#include <fstream>
#include <functional>
#include <map>
#include <memory>
#include <mutex>
#include <nlohmann/json.hpp>
#include <numbers>
#include <optional>
#include <random>
#include <sstream>
#include <string>
#include <thread>
#include <vector>

namespace {

namespace beast = boost::beast;
namespace http = beast::http;
namespace websocket = beast::websocket;
namespace net = boost::asio;
using tcp = net::ip::tcp;
using json = nlohmann::ordered_json;
using SteadyClock = std::chrono::steady_clock;

double UnixNow() {
  return std::chrono::duration<double>(std::chrono::system_clock::now().time_since_epoch()).count();
}

double SecondsSince(SteadyClock::time_point t0) {
  return std::chrono::duration<double>(SteadyClock::now() - t0).count();
}

// ------------------------------------------------------------------------------ options

struct Options {
  std::string host = "127.0.0.1";
  std::string port = "8080";
  int subscribers = 100;
  double seconds = 60;
  int versions = 0;  ///< 0: until --seconds
  int load_connections = 0;
  std::string tiles_file;
  long server_pid = 0;
  int threads = 2;
  int connect_concurrency = 128;
  double drain_seconds = 5;
  std::vector<std::string> layers = {"dem"};
  std::string ready_file;
};

[[noreturn]] void Usage(const char* why) {
  if (why) std::fprintf(stderr, "ws_bench: %s\n", why);
  std::fprintf(stderr,
               "usage: ws_bench --url http://HOST:PORT --subscribers N [--server-pid PID]\n"
               "  [--seconds S=60] [--versions K=0] [--load-connections C=0] [--tiles FILE]\n"
               "  [--threads T=2] [--layers dem[,mesh]] [--connect-concurrency M=128]\n"
               "  [--drain-seconds D=5] [--ready-file FILE]\n");
  std::exit(2);
}

Options ParseArgs(int argc, char** argv) {
  Options o;
  for (int i = 1; i < argc; ++i) {
    const std::string a = argv[i];
    if (a == "-h" || a == "--help") Usage(nullptr);
    if (i + 1 >= argc) Usage(("missing value for " + a).c_str());
    const std::string v = argv[++i];
    try {
      if (a == "--url") {
        std::string rest = v;
        if (rest.rfind("http://", 0) == 0) rest = rest.substr(7);
        if (const auto slash = rest.find('/'); slash != std::string::npos) rest.resize(slash);
        const auto colon = rest.rfind(':');
        if (colon == std::string::npos) Usage("--url needs a port");
        o.host = rest.substr(0, colon);
        o.port = rest.substr(colon + 1);
      } else if (a == "--subscribers") {
        o.subscribers = std::stoi(v);
      } else if (a == "--seconds") {
        o.seconds = std::stod(v);
      } else if (a == "--versions") {
        o.versions = std::stoi(v);
      } else if (a == "--load-connections") {
        o.load_connections = std::stoi(v);
      } else if (a == "--tiles") {
        o.tiles_file = v;
      } else if (a == "--server-pid") {
        o.server_pid = std::stol(v);
      } else if (a == "--threads") {
        o.threads = std::max(1, std::stoi(v));
      } else if (a == "--connect-concurrency") {
        o.connect_concurrency = std::max(1, std::stoi(v));
      } else if (a == "--drain-seconds") {
        o.drain_seconds = std::stod(v);
      } else if (a == "--layers") {
        o.layers.clear();
        std::stringstream ss(v);
        for (std::string l; std::getline(ss, l, ',');)
          if (!l.empty()) o.layers.push_back(l);
      } else if (a == "--ready-file") {
        o.ready_file = v;
      } else {
        Usage(("unknown option " + a).c_str());
      }
    } catch (const std::exception&) {
      Usage(("bad value for " + a).c_str());
    }
  }
  if (o.subscribers < 0 || o.load_connections < 0) Usage("counts must be >= 0");
  return o;
}

// ------------------------------------------------------------------------ measurements

/// Nearest-rank percentile of a sorted vector; NaN when empty.
double Percentile(const std::vector<double>& sorted, double q) {
  if (sorted.empty()) return NAN;
  const size_t rank = static_cast<size_t>(std::ceil(q * static_cast<double>(sorted.size())));
  return sorted[std::clamp<size_t>(rank, 1, sorted.size()) - 1];
}

json Summary(std::vector<double> v, int digits = 1) {
  std::sort(v.begin(), v.end());
  const double scale = std::pow(10.0, digits);
  auto r = [&](double x) {
    return std::isnan(x) ? json(nullptr) : json(std::round(x * scale) / scale);
  };
  return {{"n", v.size()},
          {"min", r(v.empty() ? NAN : v.front())},
          {"p50", r(Percentile(v, 0.50))},
          {"p95", r(Percentile(v, 0.95))},
          {"p99", r(Percentile(v, 0.99))},
          {"max", r(v.empty() ? NAN : v.back())}};
}

/// VmRSS and VmHWM of a process, kB (-1 if unreadable).
std::pair<long, long> ReadRss(long pid) {
  long rss = -1, hwm = -1;
  if (pid <= 0) return {rss, hwm};
  std::ifstream in("/proc/" + std::to_string(pid) + "/status");
  for (std::string line; std::getline(in, line);) {
    if (line.rfind("VmRSS:", 0) == 0) rss = std::stol(line.substr(6));
    if (line.rfind("VmHWM:", 0) == 0) hwm = std::stol(line.substr(6));
  }
  return {rss, hwm};
}

/// User + system CPU seconds of a process (-1 if unreadable).
double ReadCpuSeconds(long pid) {
  if (pid <= 0) return -1;
  std::ifstream in("/proc/" + std::to_string(pid) + "/stat");
  std::string all((std::istreambuf_iterator<char>(in)), {});
  const auto paren = all.rfind(')');
  if (paren == std::string::npos) return -1;
  std::stringstream ss(all.substr(paren + 2));
  std::vector<std::string> f;
  for (std::string t; ss >> t;) f.push_back(t);
  if (f.size() < 13) return -1;  // f[0] is field 3 (state): utime is field 14, stime 15
  return (std::stod(f[11]) + std::stod(f[12])) / static_cast<double>(sysconf(_SC_CLK_TCK));
}

double SelfCpuSeconds() {
  rusage u{};
  getrusage(RUSAGE_SELF, &u);
  auto s = [](const timeval& t) { return static_cast<double>(t.tv_sec) + t.tv_usec * 1e-6; };
  return s(u.ru_utime) + s(u.ru_stime);
}

/// `m` starts with `prefix` followed by an integer: that integer.
bool PrefixInt(std::string_view m, std::string_view prefix, int64_t& out) {
  if (m.substr(0, prefix.size()) != prefix) return false;
  const char* b = m.data() + prefix.size();
  const auto [p, ec] = std::from_chars(b, m.data() + m.size(), out);
  return ec == std::errc() && p != b;
}

// ------------------------------------------------------------------------ shared state

struct VersionStat {
  std::vector<double> recv_s;  ///< system clock, once per subscriber that got it
  size_t bytes = 0;
  double commit_time_s = NAN;
  double first_seen_s = NAN;
  std::string fetch_error;
};

struct Bench {
  explicit Bench(net::io_context& io) : ioc(io) {}
  net::io_context& ioc;
  Options opt;
  tcp::endpoint endpoint;
  std::string host_header;
  std::string subscribe_msg;
  std::vector<std::string> unwanted_keys;  ///< `"mesh":` when mesh is not subscribed to

  std::atomic<bool> stopping{false};
  std::atomic<bool> signalled{false};

  std::mutex mu;  // guards everything below up to the atomics
  std::map<int64_t, VersionStat> versions;
  std::map<int64_t, int> resyncs_by_version;
  std::map<std::string, int> connect_errors;
  std::map<std::string, int> close_reasons;
  std::vector<double> connect_ms;
  std::string first_error_message;

  std::atomic<int64_t> max_version{0};
  std::atomic<int> connected{0}, connect_done{0}, open{0};
  std::atomic<int> closed_clean{0}, closed_by_server{0}, closing{0}, pending_fetches{0};
  std::atomic<long> resyncs{0}, duplicates{0}, out_of_order{0}, error_messages{0}, pongs{0},
      poses{0}, other_messages{0}, filter_violations{0};

  void CountError(std::map<std::string, int>& m, const std::string& what) {
    std::lock_guard lock(mu);
    ++m[what];
  }
  /// Returns true when this is the first time anyone saw version `id`.
  bool RecordVersion(int64_t id, double t, size_t bytes) {
    std::lock_guard lock(mu);
    auto [it, fresh] = versions.try_emplace(id);
    it->second.recv_s.push_back(t);
    it->second.bytes = std::max(it->second.bytes, bytes);
    if (fresh) it->second.first_seen_s = t;
    int64_t m = max_version.load();
    while (id > m && !max_version.compare_exchange_weak(m, id)) {
    }
    return fresh;
  }
  void FetchCommitTime(int64_t id, int attempt = 0);
};

// ---------------------------------------------------------------------- one subscriber

class Subscriber : public std::enable_shared_from_this<Subscriber> {
 public:
  explicit Subscriber(Bench& b) : b_(b), ws_(net::make_strand(b.ioc)) {}

  std::atomic<int64_t> max_seen{0};  ///< highest version (or resync) received
  std::atomic<bool> is_open{false};

  /// Connects, upgrades and subscribes; `done` is called once, connected or not.
  void Start(std::function<void()> done) {
    done_ = std::move(done);
    started_ = SteadyClock::now();
    ws_.next_layer().expires_after(std::chrono::seconds(30));
    ws_.next_layer().async_connect(
        b_.endpoint, beast::bind_front_handler(&Subscriber::OnConnect, shared_from_this()));
  }

  /// A close frame (from any thread).
  void Close() {
    net::post(ws_.get_executor(), [self = shared_from_this()] {
      if (!self->is_open || self->closing_) return;
      self->closing_ = true;
      ++self->b_.closing;
      self->ws_.async_close(websocket::close_code::normal, [self](beast::error_code ec) {
        // The pending read ends with operation_aborted; the close handshake's result is here.
        if (ec)
          self->b_.CountError(self->b_.close_reasons, "close: " + ec.message());
        else
          ++self->b_.closed_clean;
        --self->b_.closing;
      });
    });
  }

 private:
  void Fail(const std::string& what) {
    b_.CountError(b_.connect_errors, what);
    ++b_.connect_done;
    done_();
  }
  void OnConnect(beast::error_code ec) {
    if (ec) return Fail("connect: " + ec.message());
    ws_.next_layer().expires_never();
    ws_.set_option(websocket::stream_base::timeout::suggested(beast::role_type::client));
    ws_.set_option(websocket::stream_base::decorator([](websocket::request_type& req) {
      req.set(http::field::sec_websocket_protocol, "strata.v1");
      req.set(http::field::user_agent, "ws_bench");
    }));
    ws_.async_handshake(res_, b_.host_header, "/ws",
                        beast::bind_front_handler(&Subscriber::OnHandshake, shared_from_this()));
  }
  void OnHandshake(beast::error_code ec) {
    if (ec) {
      std::string what = "handshake: " + ec.message();
      if (ec == websocket::error::upgrade_declined)  // res_ holds the server's answer
        what += " (HTTP " + std::to_string(res_.result_int()) + ")";
      return Fail(what);
    }
    if (res_[http::field::sec_websocket_protocol] != "strata.v1")
      return Fail("handshake: strata.v1 not accepted");
    ws_.text(true);
    ws_.async_write(net::buffer(b_.subscribe_msg),
                    beast::bind_front_handler(&Subscriber::OnSubscribed, shared_from_this()));
  }
  void OnSubscribed(beast::error_code ec, size_t) {
    if (ec) return Fail("subscribe: " + ec.message());
    {
      std::lock_guard lock(b_.mu);
      b_.connect_ms.push_back(SecondsSince(started_) * 1e3);
    }
    is_open = true;
    ++b_.open;
    ++b_.connected;
    ++b_.connect_done;
    done_();
    DoRead();
  }
  void DoRead() {
    ws_.async_read(buf_, beast::bind_front_handler(&Subscriber::OnRead, shared_from_this()));
  }
  void OnRead(beast::error_code ec, size_t) {
    const double t = UnixNow();  // first: the receive stamp
    if (ec) {
      is_open = false;
      --b_.open;
      if (!closing_) {
        ++b_.closed_by_server;
        std::string why = ec.message();
        if (ec == websocket::error::closed)
          why = "close frame " + std::to_string(ws_.reason().code) +
                (ws_.reason().reason.empty()
                     ? ""
                     : " " + std::string(ws_.reason().reason.data(), ws_.reason().reason.size()));
        b_.CountError(b_.close_reasons, (b_.stopping ? "while stopping: " : "") + why);
      }
      return;
    }
    const std::string m = beast::buffers_to_string(buf_.data());
    buf_.consume(buf_.size());
    Handle(m, t);
    DoRead();
  }
  void Handle(const std::string& m, double t) {
    int64_t id = 0;
    std::string type;
    // The server writes "type" first (ordered JSON): most messages need no parse.
    if (PrefixInt(m, R"({"type":"version","id":)", id)) {
      type = "version";
    } else if (PrefixInt(m, R"({"type":"resync","version":)", id)) {
      type = "resync";
    } else {
      const json j = json::parse(m, nullptr, false);
      if (j.is_object() && j.contains("type") && j["type"].is_string()) type = j["type"];
      if (type == "version" && j.contains("id") && j["id"].is_number_integer()) {
        id = j["id"].get<int64_t>();
      } else if (type == "resync" && j.contains("version") && j["version"].is_number_integer()) {
        id = j["version"].get<int64_t>();
      } else if (type == "version" || type == "resync") {
        type = "malformed";
      }
      if (type == "error") {
        ++b_.error_messages;
        std::lock_guard lock(b_.mu);
        if (b_.first_error_message.empty()) b_.first_error_message = m.substr(0, 300);
        return;
      }
    }
    if (type == "version") {
      for (const auto& k : b_.unwanted_keys)
        if (m.find(k) != std::string::npos) ++b_.filter_violations;
      if (id == last_version_) {
        ++b_.duplicates;
        return;
      }
      if (id < last_version_) ++b_.out_of_order;
      last_version_ = std::max(last_version_, id);
      if (id > max_seen) max_seen = id;
      if (b_.RecordVersion(id, t, m.size())) {
        std::fprintf(stderr, "ws_bench: version %lld pushed (%zu bytes)\n",
                     static_cast<long long>(id), m.size());
        b_.FetchCommitTime(id);
      }
    } else if (type == "resync") {
      ++b_.resyncs;
      if (id > max_seen) max_seen = id;
      std::lock_guard lock(b_.mu);
      ++b_.resyncs_by_version[id];
    } else if (type == "pong") {
      ++b_.pongs;
    } else if (type == "pose") {
      ++b_.poses;
    } else {
      ++b_.other_messages;
    }
  }

  Bench& b_;
  websocket::stream<beast::tcp_stream> ws_;
  beast::flat_buffer buf_;
  websocket::response_type res_;
  std::function<void()> done_;
  SteadyClock::time_point started_;
  int64_t last_version_ = 0;
  bool closing_ = false;
};

// --------------------------------------------------------- one HTTP GET (commit times)

/// GET `target` on a fresh connection; `done(ec, status, body)` on the connection's strand.
class Get : public std::enable_shared_from_this<Get> {
 public:
  using Done = std::function<void(beast::error_code, unsigned, std::string)>;
  Get(Bench& b, std::string target, Done done)
      : b_(b), stream_(net::make_strand(b.ioc)), done_(std::move(done)) {
    req_.method(http::verb::get);
    req_.target(target);
    req_.version(11);
    req_.set(http::field::host, b.host_header);
    req_.set(http::field::user_agent, "ws_bench");
    req_.keep_alive(false);
  }
  void Start() {
    stream_.expires_after(std::chrono::seconds(10));
    stream_.async_connect(b_.endpoint, [self = shared_from_this()](beast::error_code ec) {
      if (ec) return self->done_(ec, 0, "");
      http::async_write(self->stream_, self->req_, [self](beast::error_code ec, size_t) {
        if (ec) return self->done_(ec, 0, "");
        http::async_read(self->stream_, self->buf_, self->res_,
                         [self](beast::error_code ec, size_t) {
                           beast::error_code ignored;
                           self->stream_.socket().shutdown(tcp::socket::shutdown_both, ignored);
                           self->done_(ec, self->res_.result_int(), std::move(self->res_.body()));
                         });
      });
    });
  }

 private:
  Bench& b_;
  beast::tcp_stream stream_;
  beast::flat_buffer buf_;
  http::request<http::empty_body> req_;
  http::response<http::string_body> res_;
  Done done_;
};

void Bench::FetchCommitTime(int64_t id, int attempt) {
  ++pending_fetches;
  auto done = [this, id, attempt](beast::error_code ec, unsigned status, std::string body) {
    std::string error;
    double t = NAN;
    if (ec) {
      error = ec.message();
    } else if (status != 200) {
      error = "HTTP " + std::to_string(status);
    } else {
      const json j = json::parse(body, nullptr, false);
      if (j.is_object() && j.contains("commit_time_s") && j["commit_time_s"].is_number())
        t = j["commit_time_s"].get<double>();
      else
        error = "no commit_time_s in the answer";
    }
    if (!error.empty() && attempt < 5 && !stopping) {
      auto timer = std::make_shared<net::steady_timer>(ioc, std::chrono::milliseconds(200));
      timer->async_wait([this, id, attempt, timer](beast::error_code) {
        FetchCommitTime(id, attempt + 1);
        --pending_fetches;
      });
      return;
    }
    {
      std::lock_guard lock(mu);
      versions[id].commit_time_s = t;
      versions[id].fetch_error = error;
    }
    --pending_fetches;
  };
  std::make_shared<Get>(*this, "/api/v1/versions/" + std::to_string(id), done)->Start();
}

// ---------------------------------------------------------------------- tile load

struct TileSource {
  std::vector<std::string> paths;  ///< from --tiles; else the range below
  int z = 0, x0 = 0, x1 = -1, y0 = 0, y1 = -1;

  std::string Pick(std::mt19937_64& rng) const {
    if (!paths.empty()) return paths[rng() % paths.size()];
    const int x = x0 + static_cast<int>(rng() % static_cast<uint64_t>(x1 - x0 + 1));
    const int y = y0 + static_cast<int>(rng() % static_cast<uint64_t>(y1 - y0 + 1));
    return "/tiles/dem/" + std::to_string(z) + "/" + std::to_string(x) + "/" + std::to_string(y) +
           ".png";
  }
  uint64_t Count() const {
    return paths.empty() ? uint64_t(x1 - x0 + 1) * uint64_t(y1 - y0 + 1) : paths.size();
  }
};

/// One keep-alive HTTP connection fetching random tiles until the bench stops.
class Loader : public std::enable_shared_from_this<Loader> {
 public:
  Loader(Bench& b, const TileSource& tiles, uint64_t seed)
      : b_(b), tiles_(tiles), stream_(net::make_strand(b.ioc)), rng_(seed) {}

  std::vector<float> latency_ms;
  std::map<unsigned, long> statuses;
  std::map<std::string, long> errors;
  uint64_t bytes = 0;
  int connects = 0;
  std::atomic<bool> done{false};

  void Start() { Connect(); }

 private:
  void Connect() {
    if (b_.stopping) return Finish();
    ++connects;
    stream_.expires_after(std::chrono::seconds(10));
    stream_.async_connect(b_.endpoint, [self = shared_from_this()](beast::error_code ec) {
      if (ec) return self->Error("connect: " + ec.message());
      self->Request();
    });
  }
  void Request() {
    if (b_.stopping) return Finish();
    req_ = {};
    req_.method(http::verb::get);
    req_.target(tiles_.Pick(rng_));
    req_.version(11);
    req_.set(http::field::host, b_.host_header);
    req_.set(http::field::user_agent, "ws_bench");
    req_.keep_alive(true);
    started_ = SteadyClock::now();
    stream_.expires_after(std::chrono::seconds(30));
    http::async_write(stream_, req_, [self = shared_from_this()](beast::error_code ec, size_t) {
      if (ec) return self->Error("write: " + ec.message());
      self->res_ = {};
      http::async_read(self->stream_, self->buf_, self->res_,
                       [self](beast::error_code ec, size_t) { self->OnResponse(ec); });
    });
  }
  void OnResponse(beast::error_code ec) {
    if (ec) return Error("read: " + ec.message());
    latency_ms.push_back(static_cast<float>(SecondsSince(started_) * 1e3));
    ++statuses[res_.result_int()];
    bytes += res_.body().size();
    if (!res_.keep_alive()) {
      beast::error_code ignored;
      stream_.socket().close(ignored);
      return Connect();
    }
    Request();
  }
  void Error(const std::string& what) {
    ++errors[what];
    beast::error_code ignored;
    stream_.socket().close(ignored);
    if (b_.stopping) return Finish();
    // Reconnect after a pause (a refused connection must not spin).
    auto timer =
        std::make_shared<net::steady_timer>(stream_.get_executor(), std::chrono::milliseconds(100));
    timer->async_wait([self = shared_from_this(), timer](beast::error_code) { self->Connect(); });
  }
  void Finish() {
    beast::error_code ignored;
    stream_.socket().shutdown(tcp::socket::shutdown_both, ignored);
    stream_.socket().close(ignored);
    done = true;
  }

  Bench& b_;
  const TileSource& tiles_;
  beast::tcp_stream stream_;
  std::mt19937_64 rng_;
  beast::flat_buffer buf_;
  http::request<http::empty_body> req_;
  http::response<http::string_body> res_;
  SteadyClock::time_point started_;
};

/// A blocking GET for the setup (TileJSON).
std::pair<unsigned, std::string> SyncGet(const tcp::endpoint& ep, const std::string& host,
                                         const std::string& target) {
  net::io_context io;
  beast::tcp_stream s(io);
  s.connect(ep);
  http::request<http::empty_body> req(http::verb::get, target, 11);
  req.set(http::field::host, host);
  req.keep_alive(false);
  http::write(s, req);
  beast::flat_buffer buf;
  http::response<http::string_body> res;
  http::read(s, buf, res);
  beast::error_code ignored;
  s.socket().shutdown(tcp::socket::shutdown_both, ignored);
  return {res.result_int(), res.body()};
}

/// The DEM tiles at maxzoom inside the TileJSON bounds.
TileSource TilesFromTileJson(const tcp::endpoint& ep, const std::string& host) {
  const auto [status, body] = SyncGet(ep, host, "/tiles/dem.json");
  if (status != 200)
    throw std::runtime_error("GET /tiles/dem.json: HTTP " + std::to_string(status));
  const json j = json::parse(body);
  if (!j.contains("bounds")) throw std::runtime_error("/tiles/dem.json has no bounds (no tiles)");
  const auto b = j["bounds"];
  TileSource t;
  t.z = j["maxzoom"].get<int>();
  const double n = std::ldexp(1.0, t.z);
  auto tx = [&](double lon) { return static_cast<int>(std::floor((lon + 180.0) / 360.0 * n)); };
  auto ty = [&](double lat) {
    const double r = lat * std::numbers::pi / 180.0;
    return static_cast<int>(
        std::floor((1.0 - std::asinh(std::tan(r)) / std::numbers::pi) / 2.0 * n));
  };
  const int max = static_cast<int>(n) - 1;
  // Bounds are tile edges: shrink by a hair so an edge does not add a row of empty tiles.
  const double eps = 1e-9;
  t.x0 = std::clamp(tx(b[0].get<double>() + eps), 0, max);
  t.x1 = std::clamp(tx(b[2].get<double>() - eps), 0, max);
  t.y0 = std::clamp(ty(b[3].get<double>() - eps), 0, max);
  t.y1 = std::clamp(ty(b[1].get<double>() + eps), 0, max);
  return t;
}

}  // namespace

int main(int argc, char** argv) {
  Options opt = ParseArgs(argc, argv);

  // File descriptors: the soft limit up to the hard one.
  rlimit lim{};
  getrlimit(RLIMIT_NOFILE, &lim);
  const rlim_t soft_before = lim.rlim_cur;
  lim.rlim_cur = lim.rlim_max;
  const bool raised = setrlimit(RLIMIT_NOFILE, &lim) == 0;
  getrlimit(RLIMIT_NOFILE, &lim);
  std::fprintf(stderr, "ws_bench: RLIMIT_NOFILE %llu -> %llu (hard %llu)%s\n",
               static_cast<unsigned long long>(soft_before),
               static_cast<unsigned long long>(lim.rlim_cur),
               static_cast<unsigned long long>(lim.rlim_max), raised ? "" : ", setrlimit failed");
  const long needed = opt.subscribers + opt.load_connections + 64;
  if (static_cast<long long>(lim.rlim_cur) < needed)
    std::fprintf(stderr, "ws_bench: warning: %ld descriptors wanted, the limit is %llu\n", needed,
                 static_cast<unsigned long long>(lim.rlim_cur));

  net::io_context ioc(opt.threads);
  Bench b(ioc);
  b.opt = opt;
  try {
    tcp::resolver resolver(ioc);
    b.endpoint = *resolver.resolve(opt.host, opt.port).begin();
  } catch (const std::exception& e) {
    std::fprintf(stderr, "ws_bench: cannot resolve %s:%s: %s\n", opt.host.c_str(), opt.port.c_str(),
                 e.what());
    return 1;
  }
  b.host_header = opt.host + ":" + opt.port;
  {
    json layers = json::array();
    for (const auto& l : opt.layers) layers.push_back(l);
    b.subscribe_msg = json{{"type", "subscribe"}, {"layers", layers}}.dump();
    for (const char* known : {"dem", "mesh"})
      if (std::find(opt.layers.begin(), opt.layers.end(), known) == opt.layers.end())
        b.unwanted_keys.push_back("\"" + std::string(known) + "\":");
  }

  TileSource tiles;
  if (opt.load_connections > 0) {
    try {
      if (!opt.tiles_file.empty()) {
        std::ifstream in(opt.tiles_file);
        for (std::string line; std::getline(in, line);)
          if (!line.empty()) tiles.paths.push_back(line);
        if (tiles.paths.empty()) throw std::runtime_error("no paths in " + opt.tiles_file);
      } else {
        tiles = TilesFromTileJson(b.endpoint, b.host_header);
      }
    } catch (const std::exception& e) {
      std::fprintf(stderr, "ws_bench: tile list: %s\n", e.what());
      return 1;
    }
    if (tiles.paths.empty())
      std::fprintf(stderr, "ws_bench: load over z %d, x %d..%d, y %d..%d (%llu tiles)\n", tiles.z,
                   tiles.x0, tiles.x1, tiles.y0, tiles.y1,
                   static_cast<unsigned long long>(tiles.Count()));
  }

  // The io_context: T threads, kept alive until the end; SIGINT/SIGTERM stop the run.
  auto guard = net::make_work_guard(ioc);
  net::signal_set signals(ioc, SIGINT, SIGTERM);
  signals.async_wait([&](beast::error_code ec, int) {
    if (!ec) b.signalled = true;
  });
  std::vector<std::thread> threads;
  for (int i = 0; i < opt.threads; ++i) threads.emplace_back([&] { ioc.run(); });

  // ---- 1. subscribers
  const auto [rss_before, hwm_before] = ReadRss(opt.server_pid);
  const double server_cpu_start = ReadCpuSeconds(opt.server_pid);
  std::vector<std::shared_ptr<Subscriber>> subs;
  subs.reserve(static_cast<size_t>(opt.subscribers));
  for (int i = 0; i < opt.subscribers; ++i) subs.push_back(std::make_shared<Subscriber>(b));
  std::atomic<int> next{0}, started{0};
  std::function<void()> launch = [&] {
    const int i = next++;
    if (i >= opt.subscribers || b.signalled) return;
    ++started;
    subs[static_cast<size_t>(i)]->Start(launch);
  };
  const auto t_connect = SteadyClock::now();
  for (int i = 0; i < std::min(opt.connect_concurrency, opt.subscribers); ++i)
    net::post(ioc, launch);
  // Until every subscriber has connected or failed (or a signal stopped the launches).
  while (!(b.connect_done.load() == started.load() &&
           (started.load() == opt.subscribers || b.signalled)))
    std::this_thread::sleep_for(std::chrono::milliseconds(5));
  const double connect_s = SecondsSince(t_connect);
  std::fprintf(stderr, "ws_bench: %d of %d subscribers connected in %.2f s\n", b.connected.load(),
               opt.subscribers, connect_s);
  {
    std::lock_guard lock(b.mu);
    for (const auto& [what, n] : b.connect_errors)
      std::fprintf(stderr, "ws_bench:   %d x %s\n", n, what.c_str());
  }
  std::this_thread::sleep_for(std::chrono::seconds(1));  // the server settles
  const auto [rss_connected, hwm_connected] = ReadRss(opt.server_pid);
  const int connected = b.connected.load();
  const double per_sub_kb =
      rss_before > 0 && connected > 0 ? double(rss_connected - rss_before) / connected : NAN;
  if (rss_before > 0)
    std::fprintf(stderr,
                 "ws_bench: server VmRSS %ld kB -> %ld kB with %d subscribers: %.1f kB each\n",
                 rss_before, rss_connected, connected, per_sub_kb);

  // ---- 2. load, 3. measurement
  std::vector<std::shared_ptr<Loader>> loaders;
  for (int i = 0; i < opt.load_connections; ++i) {
    loaders.push_back(std::make_shared<Loader>(b, tiles, 0x5eed0000u + static_cast<uint64_t>(i)));
    loaders.back()->Start();
  }
  const auto t_measure = SteadyClock::now();
  const double server_cpu_measure = ReadCpuSeconds(opt.server_pid);
  const double self_cpu_measure = SelfCpuSeconds();
  if (!opt.ready_file.empty()) std::ofstream(opt.ready_file) << "ready\n";
  std::fprintf(stderr, "ws_bench: measuring (%d load connections)%s\n", opt.load_connections,
               opt.ready_file.empty() ? "" : (", ready file " + opt.ready_file).c_str());

  std::string stop_reason = "seconds";
  std::optional<SteadyClock::time_point> drain_deadline;
  while (true) {
    std::this_thread::sleep_for(std::chrono::milliseconds(20));
    if (b.signalled) {
      stop_reason = "signal";
      break;
    }
    if (SecondsSince(t_measure) >= opt.seconds) break;
    size_t seen;
    {
      std::lock_guard lock(b.mu);
      seen = b.versions.size();
    }
    if (opt.versions > 0 && seen >= static_cast<size_t>(opt.versions)) {
      if (!drain_deadline)
        drain_deadline = SteadyClock::now() +
                         std::chrono::milliseconds(static_cast<int64_t>(opt.drain_seconds * 1e3));
      const int64_t last = b.max_version.load();
      const bool all = std::all_of(subs.begin(), subs.end(), [&](const auto& s) {
        return !s->is_open || s->max_seen.load() >= last;
      });
      if (all) {
        stop_reason = "versions";
        break;
      }
      if (SteadyClock::now() >= *drain_deadline) {
        stop_reason = "versions (drain timed out)";
        break;
      }
    }
  }
  const double measure_s = SecondsSince(t_measure);
  const double server_cpu_end = ReadCpuSeconds(opt.server_pid);
  const double self_cpu_end = SelfCpuSeconds();
  const auto [rss_end, hwm_end] = ReadRss(opt.server_pid);

  // ---- 4. clean close: loaders finish their request, subscribers send a close frame.
  b.stopping = true;
  for (auto& s : subs) s->Close();
  const auto t_close = SteadyClock::now();
  while (SecondsSince(t_close) < 10) {
    const bool loaders_done =
        std::all_of(loaders.begin(), loaders.end(), [](const auto& l) { return l->done.load(); });
    if (b.open.load() == 0 && b.closing.load() == 0 && loaders_done &&
        b.pending_fetches.load() == 0)
      break;
    std::this_thread::sleep_for(std::chrono::milliseconds(10));
  }
  const double close_s = SecondsSince(t_close);
  signals.cancel();
  guard.reset();
  std::thread watchdog([&] {
    std::this_thread::sleep_for(std::chrono::seconds(3));
    ioc.stop();  // anything still pending (a subscriber that never closed)
  });
  for (auto& t : threads) t.join();
  ioc.stop();
  watchdog.join();

  // ---- summary
  json out;
  out["bench"] = "ws_bench";
  out["url"] = "http://" + b.host_header;
  out["rlimit_nofile"] = {{"soft_before", soft_before},
                          {"soft", lim.rlim_cur},
                          {"hard", lim.rlim_max},
                          {"raised", raised}};
  {
    std::lock_guard lock(b.mu);
    json errors = json::object();
    for (const auto& [what, n] : b.connect_errors) errors[what] = n;
    out["subscribers"] = {{"requested", opt.subscribers},
                          {"connected", connected},
                          {"failed", opt.subscribers - connected},
                          {"connect_errors", errors},
                          {"connect_s", std::round(connect_s * 1e3) / 1e3},
                          {"connect_concurrency", opt.connect_concurrency},
                          {"handshake_ms", Summary(b.connect_ms)},
                          {"layers", opt.layers}};
  }
  if (opt.server_pid > 0) {
    out["server"] = {
        {"pid", opt.server_pid},
        {"rss_kb_before", rss_before},
        {"rss_kb_connected", rss_connected},
        {"rss_kb_end", rss_end},
        {"hwm_kb_end", hwm_end},
        {"rss_kb_per_subscriber",
         std::isnan(per_sub_kb) ? json(nullptr) : json(std::round(per_sub_kb * 100) / 100)},
        {"cpu_s_connect", std::round((server_cpu_measure - server_cpu_start) * 100) / 100},
        {"cpu_s_measure", std::round((server_cpu_end - server_cpu_measure) * 100) / 100}};
  }
  {
    std::vector<double> lat;
    std::map<unsigned, long> statuses;
    std::map<std::string, long> errors;
    uint64_t bytes = 0;
    long reconnects = 0;
    for (const auto& l : loaders) {
      lat.insert(lat.end(), l->latency_ms.begin(), l->latency_ms.end());
      for (const auto& [s, n] : l->statuses) statuses[s] += n;
      for (const auto& [e, n] : l->errors) errors[e] += n;
      bytes += l->bytes;
      reconnects += l->connects - 1;
    }
    json st = json::object(), er = json::object();
    for (const auto& [s, n] : statuses) st[std::to_string(s)] = n;
    for (const auto& [e, n] : errors) er[e] = n;
    out["load"] = {{"connections", opt.load_connections},
                   {"tiles", opt.load_connections == 0 ? json(nullptr)
                             : tiles.paths.empty()
                                 ? json({{"z", tiles.z},
                                         {"x", {tiles.x0, tiles.x1}},
                                         {"y", {tiles.y0, tiles.y1}},
                                         {"count", tiles.Count()}})
                                 : json({{"file", opt.tiles_file}, {"count", tiles.Count()}})},
                   {"requests", lat.size()},
                   {"requests_per_s", std::round(double(lat.size()) / measure_s * 10) / 10},
                   {"mbytes", std::round(double(bytes) / 1e5) / 10},
                   {"status", st},
                   {"errors", er},
                   {"reconnects", reconnects},
                   {"latency_ms", Summary(lat)}};
  }
  {
    std::lock_guard lock(b.mu);
    json per = json::array();
    std::vector<double> all;
    for (const auto& [id, v] : b.versions) {
      std::vector<double> lat;
      for (double t : v.recv_s) lat.push_back((t - v.commit_time_s) * 1e3);
      if (!std::isnan(v.commit_time_s)) all.insert(all.end(), lat.begin(), lat.end());
      const auto [lo, hi] = std::minmax_element(v.recv_s.begin(), v.recv_s.end());
      json e = {
          {"id", id},
          {"received", v.recv_s.size()},
          {"missing", connected - static_cast<long>(v.recv_s.size())},
          {"bytes", v.bytes},
          {"commit_time_s", std::isnan(v.commit_time_s) ? json(nullptr) : json(v.commit_time_s)},
          {"latency_ms", std::isnan(v.commit_time_s) ? json(nullptr) : Summary(lat)},
          {"fanout_ms", std::round((*hi - *lo) * 1e4) / 10}};
      if (!v.fetch_error.empty()) e["commit_time_error"] = v.fetch_error;
      per.push_back(e);
    }
    json rs = json::object();
    for (const auto& [id, n] : b.resyncs_by_version) rs[std::to_string(id)] = n;
    json reasons = json::object();
    for (const auto& [why, n] : b.close_reasons) reasons[why] = n;
    out["push"] = {{"versions_seen", b.versions.size()},
                   {"latency_ms", Summary(all)},
                   {"per_version", per},
                   {"resyncs", b.resyncs.load()},
                   {"resyncs_by_version", rs},
                   {"duplicates", b.duplicates.load()},
                   {"out_of_order", b.out_of_order.load()},
                   {"filter_violations", b.filter_violations.load()},
                   {"error_messages", b.error_messages.load()},
                   {"poses", b.poses.load()},
                   {"other_messages", b.other_messages.load()}};
    if (!b.first_error_message.empty()) out["push"]["first_error"] = b.first_error_message;
    out["close"] = {{"clean", b.closed_clean.load()},
                    {"by_server", b.closed_by_server.load()},
                    {"still_open", b.open.load()},
                    {"reasons", reasons},
                    {"close_s", std::round(close_s * 1e3) / 1e3}};
  }
  out["run"] = {
      {"stop", stop_reason},
      {"measure_s", std::round(measure_s * 1e3) / 1e3},
      {"threads", opt.threads},
      {"client_cpu_s_measure", std::round((self_cpu_end - self_cpu_measure) * 100) / 100}};
  std::printf("%s\n", out.dump().c_str());
  return 0;
}
