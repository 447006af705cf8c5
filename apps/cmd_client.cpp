// `strata fetch` and `strata watch`: the C++ client library (clients/cpp) on the command
// line, against a running `strata serve`.
#include <boost/asio/io_context.hpp>
#include <boost/asio/signal_set.hpp>
#include <cctype>
#include <charconv>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <fstream>
#include <functional>
#include <memory>
#include <thread>

#include "commands.h"
#include "progress.h"
#include "strata/client/fetch.h"
#include "strata/client/watch.h"

namespace strata::apps {

namespace {

struct ServerArgs {
  std::string url = "http://127.0.0.1:8080";
  std::string token_file;
  double timeout_s = 30;
};

void AddServerOptions(CLI::App* cmd, ServerArgs& a) {
  cmd->add_option("--server", a.url, "server URL, http://HOST:PORT[/PREFIX]")
      ->capture_default_str();
  cmd->add_option("--token-file", a.token_file,
                  "file holding a bearer token (or set STRATA_TOKEN); tokens never go on the "
                  "command line, where other users see them");
  cmd->add_option("--timeout", a.timeout_s, "seconds for connecting and for each request")
      ->check(CLI::PositiveNumber)
      ->capture_default_str();
}

client::ClientOptions ClientOptionsOf(const ServerArgs& a) {
  client::ClientOptions o;
  o.timeout = std::chrono::milliseconds(static_cast<int64_t>(a.timeout_s * 1000));
  if (!a.token_file.empty()) {
    std::ifstream in(a.token_file);
    if (!in) throw DataError("cannot read the token file " + a.token_file);
    std::getline(in, o.token);
    while (!o.token.empty() && std::isspace(static_cast<unsigned char>(o.token.back())))
      o.token.pop_back();
    if (o.token.empty()) throw DataError("the token file " + a.token_file + " is empty");
  } else if (const char* t = std::getenv("STRATA_TOKEN")) {
    o.token = t;
  }
  return o;
}

/// "w,s,e,n" in degrees.
std::array<double, 4> ParseBbox(const std::string& s) {
  std::array<double, 4> b{};
  size_t pos = 0;
  for (int i = 0; i < 4; ++i) {
    const size_t comma = s.find(',', pos);
    if ((i < 3) != (comma != std::string::npos))
      throw CLI::ValidationError("--bbox", "needs w,s,e,n");
    const std::string part = s.substr(pos, comma - pos);
    char* end = nullptr;
    b[i] = std::strtod(part.c_str(), &end);
    if (part.empty() || *end != '\0' || !std::isfinite(b[i]))
      throw CLI::ValidationError("--bbox", "'" + part + "' is not a number");
    pos = comma + 1;
  }
  return b;
}

/// "Z" or "Z0-Z1".
std::array<int, 2> ParseZooms(const std::string& s) {
  auto num = [&](std::string_view t) {
    int z = 0;
    const auto [end, ec] = std::from_chars(t.data(), t.data() + t.size(), z);
    if (ec != std::errc() || end != t.data() + t.size() || z < 0 || z > 30)
      throw CLI::ValidationError("--zoom", "'" + std::string(t) + "' is not a zoom 0..30");
    return z;
  };
  const size_t dash = s.find('-');
  if (dash == std::string::npos) return {num(s), num(s)};
  const std::array<int, 2> z{num(std::string_view(s).substr(0, dash)),
                             num(std::string_view(s).substr(dash + 1))};
  if (z[0] > z[1]) throw CLI::ValidationError("--zoom", "Z0-Z1 needs Z0 <= Z1");
  return z;
}

/// Calls `stop` on SIGINT/SIGTERM while alive.
class StopOnSignal {
 public:
  explicit StopOnSignal(std::function<void()> stop) : signals_(ioc_, SIGINT, SIGTERM) {
    signals_.async_wait([stop = std::move(stop)](const boost::system::error_code& ec, int) {
      if (!ec) stop();
    });
    thread_ = std::thread([this] { ioc_.run(); });
  }
  ~StopOnSignal() {
    boost::system::error_code ignored;
    signals_.cancel(ignored);
    thread_.join();
  }

 private:
  boost::asio::io_context ioc_;
  boost::asio::signal_set signals_;
  std::thread thread_;
};

}  // namespace

void RegisterClientCommands(CLI::App& app) {
  struct FetchArgs {
    ServerArgs server;
    client::FetchOptions fetch;
    std::string bbox, zoom;
  };
  auto f = std::make_shared<FetchArgs>();
  auto* fetch = app.add_subcommand(
      "fetch",
      "Mirror a server's tiles into a directory (OUT/z/x/y.EXT): a bbox and zoom range of "
      "one layer at one version. Resumes an interrupted run and, for latest, re-fetches only "
      "the tiles whose ETag changed.");
  AddServerOptions(fetch, f->server);
  fetch->add_option("--layer", f->fetch.layer, "dem or mesh")
      ->check(CLI::IsMember({"dem", "mesh"}))
      ->capture_default_str();
  fetch->add_option("--bbox", f->bbox, "west,south,east,north in degrees (default: the site)");
  fetch->add_option("--zoom", f->zoom, "Z or Z0-Z1 (default: the layer's native zoom)");
  fetch->add_option("--version", f->fetch.version, "latest or a version id")->capture_default_str();
  fetch->add_option("--format", f->fetch.format, "dem: png (default), tif or f32; mesh: glb");
  fetch->add_option("--encoding", f->fetch.encoding, "dem png: terrarium or mapbox")
      ->check(CLI::IsMember({"terrarium", "mapbox"}))
      ->capture_default_str();
  fetch->add_option("--out", f->fetch.out_dir, "output directory")->required();
  fetch->add_option("--max-tiles", f->fetch.max_tiles, "refuse a mirror of more tiles")
      ->capture_default_str();
  fetch->callback([f] {
    if (!f->bbox.empty()) f->fetch.bbox = ParseBbox(f->bbox);
    if (!f->zoom.empty()) {
      const auto z = ParseZooms(f->zoom);
      f->fetch.min_zoom = z[0];
      f->fetch.max_zoom = z[1];
    }
    client::Client c(Unwrap(client::Endpoint::Parse(f->server.url)), ClientOptionsOf(f->server));
    std::unique_ptr<Progress> progress;
    const auto r = Unwrap(client::Fetch(c, f->fetch, [&](uint64_t done, uint64_t planned) {
      if (!progress) progress = std::make_unique<Progress>("fetch", planned, "tiles");
      progress->Update(done);
    }));
    progress.reset();
    std::printf(
        "fetch: version %lld, %llu tiles: %llu downloaded (%.1f MB), %llu not modified, %llu "
        "kept, %llu empty -> %s\n",
        static_cast<long long>(r.version), static_cast<unsigned long long>(r.planned),
        static_cast<unsigned long long>(r.downloaded), static_cast<double>(r.bytes) / 1e6,
        static_cast<unsigned long long>(r.not_modified), static_cast<unsigned long long>(r.kept),
        static_cast<unsigned long long>(r.empty), f->fetch.out_dir.c_str());
  });

  struct WatchArgs {
    ServerArgs server;
    client::WatchOptions watch;
    std::string bbox, zoom, layers;
    int64_t since = -1;
    int64_t count = 0;
    bool quiet = false;
  };
  auto w = std::make_shared<WatchArgs>();
  auto* watch = app.add_subcommand(
      "watch",
      "Subscribe to a server's changes (WS /ws) and print each message as a JSON line on "
      "stdout: version (changed tiles), resync, pose. Reconnects with backoff and catches up "
      "on versions missed meanwhile (\"catch_up\":true). Connection status goes to stderr.");
  AddServerOptions(watch, w->server);
  watch->add_option("--layers", w->layers, "comma-separated layers (default: all)");
  watch->add_option("--bbox", w->bbox, "west,south,east,north in degrees (default: all)");
  watch->add_option("--zoom", w->zoom, "Z or Z0-Z1 (default: all)");
  watch->add_option("--since", w->since,
                    "first print the versions after this id (0: all; default: only new ones)");
  watch->add_option("--count", w->count, "exit after this many version messages (0: never)")
      ->check(CLI::NonNegativeNumber);
  watch->add_flag("--quiet", w->quiet, "no connection status on stderr");
  watch->callback([w] {
    if (!w->bbox.empty()) w->watch.bbox = ParseBbox(w->bbox);
    if (!w->zoom.empty()) w->watch.zooms = ParseZooms(w->zoom);
    for (size_t pos = 0; !w->layers.empty() && pos <= w->layers.size();) {
      const size_t comma = std::min(w->layers.find(',', pos), w->layers.size());
      w->watch.layers.push_back(w->layers.substr(pos, comma - pos));
      pos = comma + 1;
    }
    if (w->since >= 0) w->watch.since = w->since;
    client::Watcher watcher(Unwrap(client::Endpoint::Parse(w->server.url)),
                            ClientOptionsOf(w->server), w->watch);
    StopOnSignal on_signal([&watcher] { watcher.Stop(); });
    int64_t versions = 0;
    const bool quiet = w->quiet;
    Unwrap(watcher.Run([&](const client::WatchEvent& e) {
      switch (e.kind) {
        case client::WatchEvent::Kind::kConnected:
          if (!quiet) std::fprintf(stderr, "watch: subscribed: %s\n", e.message.dump().c_str());
          break;
        case client::WatchEvent::Kind::kDisconnected:
          if (!quiet)
            std::fprintf(stderr, "watch: %s; retrying in %.1f s\n", e.error.c_str(),
                         static_cast<double>(e.retry_in.count()) / 1000);
          break;
        case client::WatchEvent::Kind::kMessage:
          std::printf("%s\n", e.message.dump().c_str());
          std::fflush(stdout);
          if (e.message.value("type", "") == "version" && w->count > 0 && ++versions >= w->count)
            watcher.Stop();
          break;
      }
    }));
  });
}

}  // namespace strata::apps
