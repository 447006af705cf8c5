/// @file bad_input_server.h
/// @brief The fixture of the bad-input campaign's server tests (tests/BAD_INPUTS.md): a
/// one-version store with a 12 m x 12 m DEM and mesh patch, built in well under a second
/// (no simulation), and servers over it on 127.0.0.1 port 0. The clients are live_server.h's.
#pragma once

#include <unistd.h>

#include <cmath>

#include "live_server.h"
#include "strata/mapping/products.h"
#include "strata/mapping/store.h"

namespace strata::server::live {

class BadInput : public ::testing::Test {
 protected:
  static constexpr double kLat = 40.7, kLon = -8.1;

  static void SetUpTestSuite() {
    root_ = fs::temp_directory_path() / ("strata-bad-input-" + std::to_string(::getpid()));
    fs::remove_all(root_);
    fs::create_directories(root_);
    auto store = mapping::CreateSqliteStore((root_ / "store").string(), Site());
    ASSERT_TRUE(store.ok()) << store.error().message;
    const mapping::SiteFrame frame({kLat, kLon, 0});
    mapping::TsdfVolume volume(Site().tsdf);
    const Eigen::Vector3d o(0, 0, 4);
    std::vector<Eigen::Vector3f> pts;
    for (double x = -6; x <= 6; x += 0.05)
      for (double y = -6; y <= 6; y += 0.05) pts.emplace_back(x, y, -1 + 0.1 * std::sin(x));
    for (int k = 0; k < 4; ++k) volume.IntegrateRays({{o, &pts, 1.0f}});
    const mapping::ChangeSet changes = volume.TakeChanges();
    auto rows = mapping::UpdateProducts(volume, changes, frame, **store);
    ASSERT_TRUE(rows.ok()) << rows.error().message;
    mapping::VersionRecord v;
    v.vehicle = "test-rov";
    v.log_sha256 = std::string(64, 'a');
    v.parameters = "{}";
    ASSERT_TRUE((*store)->Commit(v, volume, changes, *rows).ok());
  }
  static void TearDownTestSuite() { fs::remove_all(root_); }

  static mapping::SiteSettings Site() {
    mapping::SiteSettings site;
    site.name = "bad-input";
    site.origin_lat_deg = kLat;
    site.origin_lon_deg = kLon;
    return site;
  }
  static std::string Store() { return (root_ / "store").string(); }

  /// The native-zoom DEM tile at the site's origin (inside the patch).
  static TileId Centre(Client& c) {
    const Response r = c.Get("/tiles/dem.json");
    EXPECT_EQ(r.result_int(), 200) << r.body();
    double x_m = 0, y_m = 0;
    LonLatToMercator(kLon, kLat, x_m, y_m);
    return TileAt(x_m, y_m, json::parse(r.body()).at("maxzoom").get<int>());
  }

  /// A token file with an ingest token and a read token (returned in that order).
  static std::pair<std::string, std::string> MakeTokens(const std::string& name, ReadAccess read) {
    return WriteTokens((root_ / name).string(), read);
  }

  /// A server on an ephemeral port; `o.store_dir` defaults to the fixture's store.
  static std::unique_ptr<Server> Start(ServerOptions o = {}) {
    if (o.store_dir.empty()) o.store_dir = Store();
    o.bind = "127.0.0.1:0";
    auto s = Server::Start(o);
    EXPECT_TRUE(s.ok()) << s.error().message;
    return s.ok() ? std::move(*s) : nullptr;
  }

  /// The "error" object of a JSON error response (fails the test if it is none).
  static json ErrorOf(const Response& r) {
    EXPECT_EQ(r[http::field::content_type], "application/json") << r.body();
    const json j = json::parse(r.body(), nullptr, false);
    EXPECT_TRUE(j.is_object() && j.contains("error")) << r.body();
    if (!j.is_object() || !j.contains("error")) return json::object();
    EXPECT_EQ(j["error"]["status"], r.result_int()) << r.body();
    return j["error"];
  }

  static inline fs::path root_;
};

/// A /ws client whose receive buffer is set small before it connects (so that TCP never
/// has to shrink an advertised window), to be a slow reader.
class SlowWs {
 public:
  SlowWs(uint16_t port, int rcvbuf) : ws_(ioc_) {
    auto& s = ws_.next_layer();
    s.open(tcp::v4());
    s.set_option(net::socket_base::receive_buffer_size(rcvbuf));
    s.connect({net::ip::make_address("127.0.0.1"), port});
    watchdog_.emplace(s.native_handle(), 60s);
    ws_.handshake("127.0.0.1", "/ws");
  }
  websocket::stream<tcp::socket>& stream() { return ws_; }

 private:
  net::io_context ioc_;
  websocket::stream<tcp::socket> ws_;
  std::optional<Watchdog> watchdog_;
};

/// Commits `n` versions to `store_dir` (another writer than the server, as `strata ingest`
/// would be), each writing `tiles` DEM rows, so that each version message is large.
inline void CommitVersions(const std::string& store_dir, int n, int tiles) {
  auto store = mapping::OpenSqliteStore(store_dir, mapping::OpenMode::kWrite);
  ASSERT_TRUE(store.ok()) << store.error().message;
  const mapping::TsdfVolume volume((*store)->site().tsdf);
  for (int v = 0; v < n; ++v) {
    std::vector<mapping::TileRow> rows;
    for (int i = 0; i < tiles; ++i)
      rows.push_back({"dem", {21, 1000000 + i, 700000 + v}, 0, {}, "x"});
    mapping::VersionRecord meta;
    meta.vehicle = "flood";
    meta.log_sha256 = std::string(64, 'f');
    meta.parameters = "{}";
    ASSERT_TRUE((*store)->Commit(meta, volume, mapping::ChangeSet{}, std::move(rows)).ok());
  }
}

}  // namespace strata::server::live
