// The C++ client library (clients/cpp) against the real server over 127.0.0.1: URL
// parsing, JSON calls, `Fetch` (a mirror equal to the server's tiles, resumed after an
// interruption, re-fetching only what an ingest changed) and `Watcher` (every version of
// an ingest pushed live after its commit, catch-up across a server restart, a refused
// token ends the watch).
#include <atomic>
#include <future>
#include <set>

#include "../server/live_server.h"
#include "strata/client/fetch.h"
#include "strata/client/watch.h"

namespace strata::server::live {
namespace {

using client::Endpoint;

/// How late after its commit_time_s a live version may arrive in these tests (see the
/// comment where it is used).
constexpr double kLiveBound_s = 5.0 * kSlowBuild;

double UnixNow() {
  return std::chrono::duration<double>(std::chrono::system_clock::now().time_since_epoch()).count();
}

client::Client ClientOf(const Server& s, client::ClientOptions o = {}) {
  return client::Client(*Endpoint::Parse("http://127.0.0.1:" + std::to_string(s.port())), o);
}

/// Ingests the second survey of the site into `store` (a version every 20 s of data).
std::vector<int64_t> IngestSecond(const std::string& store, const std::string& log) {
  ingest::IngestOptions o;
  o.log_path = log;
  o.store_dir = store;
  o.poses_path = (fs::path(log).parent_path() / "truth/trajectory.tum").string();
  o.version_every_s = 20;
  auto r = ingest::IngestLog(o);
  EXPECT_TRUE(r.ok()) << r.error().message;
  std::vector<int64_t> ids;
  if (r.ok()) ids = r->versions;
  return ids;
}

/// A third survey of the site (seed 3), simulated on first use.
std::string ThirdLog(const fs::path& root) {
  const fs::path dir = root / "sim3";
  if (!fs::exists(dir / "survey.slog")) {
    sim::SimOptions c;
    EXPECT_TRUE(sim::ScenarioConfig("small", c));
    c.seed = 3;
    auto s = sim::Simulate(c, dir.string());
    EXPECT_TRUE(s.ok()) << s.error().message;
  }
  return (dir / "survey.slog").string();
}

/// Every regular file below `dir` but the mirror's state, relative path -> bytes.
std::map<std::string, std::string> Files(const fs::path& dir) {
  std::map<std::string, std::string> out;
  for (const auto& e : fs::recursive_directory_iterator(dir)) {
    const std::string rel = fs::relative(e.path(), dir).string();
    if (e.is_regular_file() && !rel.starts_with(".strata-fetch")) {
      std::ifstream in(e.path(), std::ios::binary);
      out[rel] = {std::istreambuf_iterator<char>(in), {}};
    }
  }
  return out;
}

TEST(ClientEndpoint, ParsesAndRefuses) {
  auto e = Endpoint::Parse("http://10.0.0.5:8080/strata/");
  ASSERT_TRUE(e.ok());
  EXPECT_EQ(e->host, "10.0.0.5");
  EXPECT_EQ(e->port, "8080");
  EXPECT_EQ(e->prefix, "/strata");
  EXPECT_EQ(e->Url(), "http://10.0.0.5:8080/strata");
  auto v6 = Endpoint::Parse("http://[::1]:9000");
  ASSERT_TRUE(v6.ok());
  EXPECT_EQ(v6->host, "::1");
  EXPECT_EQ(v6->Url(), "http://[::1]:9000");
  EXPECT_EQ(Endpoint::Parse("http://example.org")->port, "80");
  for (const char* bad : {"ftp://x", "http://", "http://h:0", "http://h:70000", "http://h:8x",
                          "http://u:p@h", "http://h/?q=1", "https://h", "http://[::1"}) {
    auto r = Endpoint::Parse(bad);
    EXPECT_FALSE(r.ok()) << bad;
    if (!r.ok()) {
      EXPECT_NE(r.error().message.find(bad), std::string::npos) << r.error().message;
    }
  }
  EXPECT_EQ(client::QueryEscape("a b/é"), "a%20b%2F%C3%A9");
}

TEST_F(LiveServer, ClientGetsJsonAndNamesServerErrors) {
  auto server = Start();
  ASSERT_TRUE(server);
  auto c = ClientOf(*server);
  auto latest = c.Latest();
  ASSERT_TRUE(latest.ok()) << latest.error().message;
  EXPECT_EQ(*latest, versions_);
  auto all = c.Versions();
  ASSERT_TRUE(all.ok());
  ASSERT_EQ(static_cast<int64_t>(all->size()), versions_);
  EXPECT_EQ((*all)[0]["id"], 1);
  auto missing = c.GetJson("/api/v1/versions/999");
  ASSERT_FALSE(missing.ok());
  EXPECT_EQ(missing.error().code, ErrorCode::kNotFound);
  EXPECT_NE(missing.error().message.find("/api/v1/versions/999: 404"), std::string::npos)
      << missing.error().message;
  // The same connection survives the server closing an idle keep-alive connection.
  server->Stop();
  server.reset();
  auto down = c.Latest();
  ASSERT_FALSE(down.ok());
  EXPECT_EQ(down.error().code, ErrorCode::kIo);
}

TEST_F(LiveServer, FetchMirrorsResumesAndRefetchesOnlyChangedTiles) {
  const std::string store = CopyStore("store-fetch");
  const std::string log2 = SecondLog();
  ServerOptions so;
  so.store_dir = store;
  auto server = Start(so);
  ASSERT_TRUE(server);
  auto c = ClientOf(*server);
  const fs::path out = root_ / "mirror";
  fs::remove_all(out);
  client::FetchOptions o;
  o.out_dir = out.string();
  o.format = "f32";

  // An interrupted first run: the progress callback throws after 5 tiles.
  struct Interrupt {};
  EXPECT_THROW((void)client::Fetch(c, o,
                                   [](uint64_t done, uint64_t) {
                                     if (done == 5) throw Interrupt{};
                                   }),
               Interrupt);
  auto first = client::Fetch(c, o);
  ASSERT_TRUE(first.ok()) << first.error().message;
  EXPECT_EQ(first->version, versions_);
  EXPECT_EQ(first->kept, 5u) << "the interrupted run's tiles are not requested again";
  EXPECT_EQ(first->downloaded + first->empty + first->kept, first->planned);
  ASSERT_GT(first->planned, 8u);

  // The mirror equals the server's tiles at that version, byte for byte.
  const auto files = Files(out);
  EXPECT_EQ(files.size(), first->planned - first->empty);
  for (const auto& [rel, bytes] : files) {
    const std::string zxy = rel.substr(0, rel.size() - 4);
    auto r = c.Get("/tiles/dem/" + zxy + ".f32?v=" + std::to_string(first->version));
    ASSERT_TRUE(r.ok());
    ASSERT_EQ(r->status, 200) << rel;
    EXPECT_EQ(r->body, bytes) << rel;
  }
  // Again: nothing is requested (the version is immutable).
  auto again = client::Fetch(c, o);
  ASSERT_TRUE(again.ok());
  EXPECT_EQ(again->kept, again->planned);

  // A new survey: `latest` moves on, and only the tiles it changed are downloaded; the
  // rest answer 304 to their ETags.
  const auto ids = IngestSecond(store, log2);
  ASSERT_FALSE(ids.empty());
  std::set<std::string> changed;
  for (int64_t id : ids) {
    auto ch = c.GetJson("/api/v1/versions/" + std::to_string(id) + "/changes");
    ASSERT_TRUE(ch.ok());
    for (const char* key : {"changed", "removed"})
      if (ch->contains(key) && (*ch)[key].contains("dem"))
        for (const auto& t : (*ch)[key]["dem"])
          if (t[0] == (*c.GetJson("/tiles/dem.json"))["maxzoom"])
            changed.insert(std::to_string(t[0].get<int>()) + "/" + std::to_string(t[1].get<int>()) +
                           "/" + std::to_string(t[2].get<int>()));
  }
  auto next = client::Fetch(c, o);
  ASSERT_TRUE(next.ok()) << next.error().message;
  EXPECT_EQ(next->version, ids.back());
  EXPECT_GT(next->downloaded, 0u);
  EXPECT_GT(next->not_modified, 0u) << "a survey of part of the site leaves tiles unchanged";
  EXPECT_LE(next->downloaded + next->empty, changed.size())
      << "only tiles a version changed are downloaded again";
  EXPECT_EQ(next->downloaded + next->not_modified + next->empty, next->planned);

  // A mirror of another format into the same directory is refused.
  client::FetchOptions png = o;
  png.format = "png";
  auto mixed = client::Fetch(c, png);
  ASSERT_FALSE(mixed.ok());
  EXPECT_NE(mixed.error().message.find("holds a mirror of dem f32"), std::string::npos)
      << mixed.error().message;
  // Zooms beyond the pyramid name its range.
  client::FetchOptions deep = o;
  deep.out_dir = (root_ / "mirror-deep").string();
  deep.min_zoom = deep.max_zoom = 30;
  auto d = client::Fetch(c, deep);
  ASSERT_FALSE(d.ok());
  EXPECT_NE(d.error().message.find("outside the layer's"), std::string::npos);
}

/// Runs a Watcher on its own thread, collecting its events.
class WatchThread {
 public:
  WatchThread(uint16_t port, client::WatchOptions w, client::ClientOptions o = {})
      : watcher_(*Endpoint::Parse("http://127.0.0.1:" + std::to_string(port)), o, std::move(w)) {
    thread_ = std::thread([this] {
      result_.set_value(watcher_.Run([this](const client::WatchEvent& e) {
        std::lock_guard lock(mu_);
        events_.push_back({e, UnixNow()});
        cv_.notify_all();
      }));
    });
  }
  ~WatchThread() {
    watcher_.Stop();
    thread_.join();
  }
  /// Waits until `pred(events)` holds or `timeout` passes.
  template <class Pred>
  bool WaitFor(std::chrono::milliseconds timeout, Pred pred) {
    std::unique_lock lock(mu_);
    return cv_.wait_for(lock, timeout, [&] { return pred(events_); });
  }
  std::future<Result<void>> result() { return result_.get_future(); }
  void Stop() { watcher_.Stop(); }
  struct Stamped {
    client::WatchEvent event;
    double received_s;
  };
  /// One line per event, for failure messages.
  static std::string Describe(const std::vector<Stamped>& ev) {
    std::string out;
    for (const auto& e : ev) {
      out += std::to_string(e.received_s) + " ";
      switch (e.event.kind) {
        case client::WatchEvent::Kind::kConnected:
          out += "connected\n";
          break;
        case client::WatchEvent::Kind::kDisconnected:
          out += "disconnected: " + e.event.error + "\n";
          break;
        case client::WatchEvent::Kind::kMessage:
          out += e.event.message.dump().substr(0, 120) + "\n";
          break;
      }
    }
    return out;
  }
  static std::vector<int64_t> VersionIds(const std::vector<Stamped>& ev) {
    std::vector<int64_t> ids;
    for (const auto& e : ev)
      if (e.event.kind == client::WatchEvent::Kind::kMessage &&
          e.event.message["type"] == "version")
        ids.push_back(e.event.message["id"]);
    return ids;
  }

 private:
  client::Watcher watcher_;
  std::mutex mu_;
  std::condition_variable cv_;
  std::vector<Stamped> events_;
  std::promise<Result<void>> result_;
  std::thread thread_;
};

TEST_F(LiveServer, WatchDeliversEachVersionLiveAndCatchesUpAfterARestart) {
  const std::string store = CopyStore("store-watch");
  const std::string log2 = SecondLog();
  ServerOptions so;
  so.store_dir = store;
  auto server = Start(so);
  ASSERT_TRUE(server);
  const uint16_t port = server->port();
  client::WatchOptions w;
  w.layers = {"dem"};
  w.backoff_min = std::chrono::milliseconds(50);
  w.backoff_max = std::chrono::milliseconds(400);
  WatchThread watch(port, w);
  auto result = watch.result();
  ASSERT_TRUE(watch.WaitFor(10s * kSlowBuild, [](const auto& ev) { return !ev.empty(); }));

  const auto ids = IngestSecond(store, log2);
  ASSERT_GE(ids.size(), 2u);
  ASSERT_TRUE(watch.WaitFor(5s * kSlowBuild,
                            [&](const auto& ev) {
                              const auto got = WatchThread::VersionIds(ev);
                              return !got.empty() && got.back() == ids.back();
                            }))
      << [&] {
           std::string d;
           watch.WaitFor(0s, [&](const auto& ev) {
             d = WatchThread::Describe(ev);
             return true;
           });
           return d;
         }();
  auto c = ClientOf(*server);
  std::vector<WatchThread::Stamped> events;
  watch.WaitFor(0s, [&](const auto& ev) {
    events = ev;
    return true;
  });
  EXPECT_EQ(WatchThread::VersionIds(events), ids) << "each version once, in order:\n"
                                                  << WatchThread::Describe(events);
  double max_latency = 0;
  for (const auto& e : events) {
    if (e.event.kind != client::WatchEvent::Kind::kMessage) continue;
    const auto& m = e.event.message;
    EXPECT_FALSE(m.contains("catch_up"));
    auto v = c.GetJson("/api/v1/versions/" + std::to_string(m["id"].get<int64_t>()));
    ASSERT_TRUE(v.ok());
    // Live, not caught up later. The latency itself (tens of milliseconds; the issue
    // asks for under a second) is measured by bench/push.sh; here the bound only has to
    // hold on a loaded CI machine, where commit_time_s is stamped before the commit's
    // transaction.
    const double latency = e.received_s - (*v)["commit_time_s"].get<double>();
    max_latency = std::max(max_latency, latency);
    EXPECT_LT(latency, kLiveBound_s)
        << "version " << m["id"] << " came " << latency << " s after its commit";
    EXPECT_TRUE(m["changed"].contains("dem"));
    EXPECT_FALSE(m["changed"].contains("mesh")) << "only the subscribed layer";
  }

  std::printf("watch: %zu versions, the slowest %.3f s after its commit_time_s\n", ids.size(),
              max_latency);
  // The server goes away; a version is committed while it is down; the watcher
  // reconnects to the restarted server and delivers it from the API, once.
  const std::string third_log = ThirdLog(root_);  // simulated first: the port is free briefly
  server->Stop();
  server.reset();
  ASSERT_TRUE(watch.WaitFor(5s * kSlowBuild, [](const auto& ev) {
    return ev.back().event.kind == client::WatchEvent::Kind::kDisconnected;
  }));
  const auto third = IngestSecond(store, third_log);
  ASSERT_FALSE(third.empty());
  so.bind = "127.0.0.1:" + std::to_string(port);
  // The same port again. Meanwhile another socket may hold it for a moment (the port came
  // from the ephemeral range, where the watcher's own reconnects can land), so a few tries.
  auto restarted = Server::Start(so);
  for (int i = 0; i < 50 && !restarted.ok(); ++i) {
    std::this_thread::sleep_for(100ms);
    restarted = Server::Start(so);
  }
  ASSERT_TRUE(restarted.ok()) << restarted.error().message;
  ASSERT_TRUE(watch.WaitFor(10s * kSlowBuild, [&](const auto& ev) {
    const auto got = WatchThread::VersionIds(ev);
    return !got.empty() && got.back() == third.back();
  })) << "the versions committed while the server was down are caught up";
  watch.WaitFor(0s, [&](const auto& ev) {
    events = ev;
    return true;
  });
  std::vector<int64_t> all = ids;
  all.insert(all.end(), third.begin(), third.end());
  EXPECT_EQ(WatchThread::VersionIds(events), all) << "each version once, in order";
  int caught_up = 0;
  for (const auto& e : events)
    if (e.event.kind == client::WatchEvent::Kind::kMessage &&
        e.event.message.contains("catch_up")) {
      ++caught_up;
      EXPECT_TRUE(e.event.message["changed"].contains("dem"));
      EXPECT_FALSE(e.event.message["changed"].contains("mesh")) << "filtered like the server";
    }
  EXPECT_EQ(caught_up, static_cast<int>(third.size())) << WatchThread::Describe(events);
  (*restarted)->Stop();
  (*restarted).reset();
  watch.Stop();
  ASSERT_EQ(result.wait_for(5s * kSlowBuild), std::future_status::ready);
  EXPECT_TRUE(result.get().ok());
}

TEST_F(LiveServer, WatchEndsOnARefusedTokenInsteadOfRetrying) {
  MakeTokens("watch-auth.json", ReadAccess::kToken);
  ServerOptions so;
  so.auth_file = AuthPath("watch-auth.json");
  auto server = Start(so);
  ASSERT_TRUE(server);
  client::ClientOptions bad;
  bad.token = "not-a-token";
  client::WatchOptions w;
  w.since = 0;
  WatchThread watch(server->port(), w, bad);
  auto result = watch.result();
  ASSERT_EQ(result.wait_for(10s * kSlowBuild), std::future_status::ready);
  const auto r = result.get();
  ASSERT_FALSE(r.ok());
  EXPECT_NE(r.error().message.find("401"), std::string::npos) << r.error().message;
}

TEST_F(LiveServer, WatchCliPrintsTheVersionsOfAnIngestAsJsonLines) {
  const std::string store = CopyStore("store-watch-cli");
  const std::string log2 = SecondLog();
  ServerOptions so;
  so.store_dir = store;
  auto server = Start(so);
  ASSERT_TRUE(server);
  // --since: the versions already there first, then the new ones; --count ends it.
  const int64_t want = versions_ + 1;
  const std::string cmd = std::string(STRATA_BIN) + " watch --quiet --server http://127.0.0.1:" +
                          std::to_string(server->port()) + " --since " +
                          std::to_string(versions_ - 1) + " --count 2 --layers dem";
  FILE* p = ::popen(cmd.c_str(), "r");
  ASSERT_NE(p, nullptr);
  auto ingest = std::async(std::launch::async, [&] { return IngestSecond(store, log2); });
  std::vector<json> lines;
  std::vector<double> received_s;
  char buf[1 << 16];
  while (lines.size() < 2 && std::fgets(buf, sizeof buf, p)) {
    lines.push_back(json::parse(buf));
    received_s.push_back(UnixNow());
  }
  EXPECT_EQ(::pclose(p), 0);
  ASSERT_EQ(lines.size(), 2u);
  EXPECT_EQ(lines[0]["type"], "version");
  EXPECT_EQ(lines[0]["id"], versions_);
  EXPECT_EQ(lines[0]["catch_up"], true);
  EXPECT_EQ(lines[1]["id"], want);
  auto v = ClientOf(*server).GetJson("/api/v1/versions/" + std::to_string(want));
  ASSERT_TRUE(v.ok());
  const double latency = received_s[1] - (*v)["commit_time_s"].get<double>();
  std::printf("strata watch: version %lld printed %.3f s after its commit_time_s\n",
              static_cast<long long>(want), latency);
  EXPECT_LT(latency, kLiveBound_s);
  EXPECT_FALSE(ingest.get().empty());
}

}  // namespace
}  // namespace strata::server::live
