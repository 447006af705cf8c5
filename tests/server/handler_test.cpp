// The request handler as a pure function: routes, ETag/304, caching, gzip, errors, auth.
#include "strata/server/handler.h"

#include <gtest/gtest.h>
#include <unistd.h>
#include <zlib.h>

#include <cmath>
#include <cstring>
#include <filesystem>
#include <nlohmann/json.hpp>

#include "strata/mapping/products.h"

namespace strata::server {
namespace {

namespace fs = std::filesystem;
using nlohmann::json;

/// A two-version store with DEM rows: a floor patch, then the same patch dug 1 m.
class HandlerTest : public ::testing::Test {
 protected:
  static void SetUpTestSuite() {
    dir_ = new fs::path(fs::temp_directory_path() / ("strata-handler-" + std::to_string(getpid())));
    fs::remove_all(*dir_);
    mapping::SiteSettings site;
    site.name = "handler-test";
    site.origin_lat_deg = 40.7;
    site.origin_lon_deg = -8.1;
    auto store = mapping::CreateSqliteStore(dir_->string(), site);
    ASSERT_TRUE(store.ok()) << store.error().message;
    const mapping::SiteFrame frame({40.7, -8.1, 0});
    mapping::TsdfVolume volume(site.tsdf);
    for (double floor_z : {-1.0, -2.0}) {
      const Eigen::Vector3d o(0, 0, 4);
      std::vector<Eigen::Vector3f> pts;
      for (double x = -6; x <= 6; x += 0.05)
        for (double y = -6; y <= 6; y += 0.05) pts.emplace_back(x, y, floor_z + 0.1 * std::sin(x));
      for (int k = 0; k < 4; ++k) volume.IntegrateRays({{o, &pts, 1.0f}});
      const mapping::ChangeSet changes = volume.TakeChanges();
      auto rows = mapping::UpdateProducts(volume, changes, frame, **store);
      ASSERT_TRUE(rows.ok());
      mapping::VersionRecord v;
      v.vehicle = "test-rov";
      v.log_sha256 = std::string(64, floor_z < -1.5 ? 'b' : 'a');
      v.parameters = "{\"k\":1}";
      ASSERT_TRUE((*store)->Commit(v, volume, changes, *rows).ok());
    }
  }
  static void TearDownTestSuite() {
    fs::remove_all(*dir_);
    delete dir_;
  }

  void SetUp() override {
    auto s = TileService::Open(dir_->string());
    ASSERT_TRUE(s.ok()) << s.error().message;
    service_ = std::move(*s);
    ctx_.service = service_.get();
    ctx_.auth = &auth_;
    ctx_.tickets = &tickets_;
    ctx_.metrics = &metrics_;
    ctx_.allowed_hosts = {"example.test:8080"};
    ctx_.default_base = "http://10.0.0.7:8080";
    const LayerBounds b = service_->Bounds("dem");
    ASSERT_TRUE(b.any);
    double mx = 0, my = 0;
    LonLatToMercator(-8.1, 40.7, mx, my);
    centre_ = TileAt(mx, my, b.native_zoom);
  }

  HttpResponse Get(const std::string& target, std::map<std::string, std::string> headers = {}) {
    HttpRequest r;
    r.method = "GET";
    r.target = target;
    r.headers = std::move(headers);
    r.headers.emplace("host", "example.test:8080");
    return HandleRequest(r, ctx_);
  }
  static std::string HeaderOf(const HttpResponse& r, const std::string& name) {
    for (const auto& [k, v] : r.headers)
      if (k == name) return v;
    return "";
  }
  std::string TilePath(const TileId& t, const std::string& ext) {
    return "/tiles/dem/" + std::to_string(t.z) + "/" + std::to_string(t.x) + "/" +
           std::to_string(t.y) + "." + ext;
  }

  static fs::path* dir_;
  std::unique_ptr<TileService> service_;
  Auth auth_;
  TicketBook tickets_;
  Metrics metrics_;
  HandlerContext ctx_;
  TileId centre_;
};
fs::path* HandlerTest::dir_ = nullptr;

std::vector<float> Floats(const std::string& bytes) {
  std::vector<float> f(bytes.size() / 4);
  std::memcpy(f.data(), bytes.data(), f.size() * 4);
  return f;
}

TEST_F(HandlerTest, SiteAndTileJson) {
  HttpResponse r = Get("/api/v1/site");
  ASSERT_EQ(r.status, 200);
  json site = json::parse(*r.body);
  EXPECT_EQ(site["name"], "handler-test");
  EXPECT_EQ(site["latest_version"], 2);
  r = Get("/tiles/dem.json?encoding=mapbox&v=1");
  ASSERT_EQ(r.status, 200);
  json tj = json::parse(*r.body);
  EXPECT_EQ(tj["tilejson"], "3.0.0");
  EXPECT_EQ(tj["tiles"][0],
            "http://example.test:8080/tiles/dem/{z}/{x}/{y}.png?encoding=mapbox&v=1");
  EXPECT_EQ(tj["maxzoom"], 21);  // 0.1 m voxels at 40.7 N
  EXPECT_LE(tj["minzoom"].get<int>(), 21);
  const auto b = tj["bounds"];
  EXPECT_LT(b[0].get<double>(), -8.1);
  EXPECT_GT(b[2].get<double>(), -8.1);
  EXPECT_LT(b[1].get<double>(), 40.7);
  EXPECT_GT(b[3].get<double>(), 40.7);
  EXPECT_EQ(Get("/tiles/dem.json?encoding=lerc").status, 400);
}

TEST_F(HandlerTest, TheHeadIsTheLatestVersionSigned) {
  const HttpResponse r = Get("/api/v1/head");
  ASSERT_EQ(r.status, 200) << *r.body;
  EXPECT_EQ(HeaderOf(r, "Cache-Control"), "no-cache");
  const json head = json::parse(*r.body);
  EXPECT_EQ(head["format"], "strata-head/1");
  EXPECT_EQ(head["version"], 2);
  const json v2 = json::parse(*Get("/api/v1/versions/2").body);
  EXPECT_EQ(head["hash"], v2["hash"]);
  EXPECT_EQ(head["signature_ed25519"], v2["signature_ed25519"]);
  EXPECT_EQ(head["site"], "handler-test");
}

TEST_F(HandlerTest, TileJsonUrlsNameOnlyAConfiguredHost) {
  // A Host the server was not given is not advertised (a cache in front of the server
  // would keep it for everyone): the bound address instead. Host compares in any case.
  for (const char* host : {"evil.example", "example.test:8081", "example.test"}) {
    HttpRequest r{"GET", "/tiles/mesh.json", {{"host", host}}};
    const json tj = json::parse(*HandleRequest(r, ctx_).body);
    EXPECT_EQ(tj["tiles"][0], "http://10.0.0.7:8080/tiles/mesh/{z}/{x}/{y}.glb") << host;
  }
  HttpRequest upper{"GET", "/tiles/mesh.json", {{"host", "EXAMPLE.test:8080"}}};
  EXPECT_EQ(json::parse(*HandleRequest(upper, ctx_).body)["tiles"][0],
            "http://example.test:8080/tiles/mesh/{z}/{x}/{y}.glb");
  ctx_.tls = true;
  EXPECT_EQ(json::parse(*HandleRequest(upper, ctx_).body)["tiles"][0],
            "https://example.test:8080/tiles/mesh/{z}/{x}/{y}.glb");
  ctx_.public_url = "https://maps.example.org/strata";
  EXPECT_EQ(json::parse(*HandleRequest(upper, ctx_).body)["tiles"][0],
            "https://maps.example.org/strata/tiles/mesh/{z}/{x}/{y}.glb");
}

TEST_F(HandlerTest, TilesArePinnedOrLatestWithEtagsAnd304) {
  const std::string path = TilePath(centre_, "f32");
  HttpResponse v1 = Get(path + "?v=1"), latest = Get(path);
  ASSERT_EQ(v1.status, 200);
  ASSERT_EQ(latest.status, 200);
  EXPECT_EQ(HeaderOf(v1, "Cache-Control"), "public, max-age=31536000, immutable");
  EXPECT_EQ(HeaderOf(latest, "Cache-Control"), "public, max-age=5");
  ASSERT_EQ(v1.body->size(), 256u * 256 * 4);
  // The dig: the latest tile is ~1 m below version 1's, cell by cell.
  const auto a = Floats(*v1.body), b = Floats(*latest.body);
  double sum = 0;
  int n = 0;
  for (size_t k = 0; k < a.size(); ++k) {
    if (std::isnan(a[k]) || std::isnan(b[k])) continue;
    sum += a[k] - b[k];
    ++n;
  }
  ASSERT_GT(n, 10000);
  EXPECT_GT(sum / n, 0.5);
  // ETag and 304, also through a list.
  const std::string etag = HeaderOf(v1, "ETag");
  ASSERT_FALSE(etag.empty());
  EXPECT_NE(etag, HeaderOf(latest, "ETag"));
  HttpResponse again = Get(path + "?v=1", {{"if-none-match", "\"x\", " + etag}});
  EXPECT_EQ(again.status, 304);
  EXPECT_FALSE(again.body);
  EXPECT_EQ(HeaderOf(again, "ETag"), etag);
  EXPECT_EQ(Get(path + "?v=1", {{"if-none-match", HeaderOf(latest, "ETag")}}).status, 200);
  // Every encoding of the same tile.
  HttpResponse png = Get(TilePath(centre_, "png") + "?encoding=mapbox");
  ASSERT_EQ(png.status, 200);
  EXPECT_EQ(HeaderOf(png, "Content-Type"), "image/png");
  EXPECT_EQ(png.body->substr(1, 3), "PNG");
  HttpResponse tif = Get(TilePath(centre_, "tif"));
  ASSERT_EQ(tif.status, 200);
  EXPECT_EQ(HeaderOf(tif, "Content-Type"), "image/tiff");
  EXPECT_EQ(Get(path + "?v=3").status, 404);
  EXPECT_EQ(Get(path + "?v=zero").status, 400);
}

TEST_F(HandlerTest, FloatTilesAreGzippedWhenAccepted) {
  const std::string path = TilePath(centre_, "f32") + "?v=2";
  HttpResponse plain = Get(path), gz = Get(path, {{"accept-encoding", "br, gzip"}});
  ASSERT_EQ(gz.status, 200);
  EXPECT_EQ(HeaderOf(gz, "Content-Encoding"), "gzip");
  EXPECT_EQ(HeaderOf(gz, "Vary"), "Accept-Encoding");
  EXPECT_NE(HeaderOf(gz, "ETag"), HeaderOf(plain, "ETag"));
  EXPECT_LT(gz.body->size(), plain.body->size());
  std::string out(plain.body->size(), '\0');
  z_stream z{};
  inflateInit2(&z, 15 + 16);
  z.next_in = reinterpret_cast<Bytef*>(const_cast<char*>(gz.body->data()));
  z.avail_in = static_cast<uInt>(gz.body->size());
  z.next_out = reinterpret_cast<Bytef*>(out.data());
  z.avail_out = static_cast<uInt>(out.size());
  EXPECT_EQ(inflate(&z, Z_FINISH), Z_STREAM_END);
  inflateEnd(&z);
  EXPECT_TRUE(out == *plain.body);
}

TEST_F(HandlerTest, TilesOutsideTheSiteAreAnsweredWithoutTouchingTheCache) {
  // The probe's 2.9 M random mesh requests each left a row look-up in the cache.
  ASSERT_EQ(Get(TilePath(centre_, "png")).status, 200);
  const size_t bytes = service_->cache_bytes(), entries = service_->cache_entries();
  const int z = centre_.z;
  for (int i = 0; i < 2000; ++i) {
    const int x = (centre_.x + 1000 + 7919 * i) % (1 << z),
              y = (centre_.y + 500 + 104729 * i) % (1 << z);
    EXPECT_EQ(Get("/tiles/mesh/" + std::to_string(z) + "/" + std::to_string(x) + "/" +
                  std::to_string(y) + ".glb")
                  .status,
              204);
    EXPECT_EQ(Get("/tiles/dem/" + std::to_string(z) + "/" + std::to_string(x) + "/" +
                  std::to_string(y) + ".png")
                  .status,
              204);
  }
  // Deeper than the native zoom, inside the footprint: no tile either.
  for (int dz = 1; dz <= 5; ++dz) {
    const std::string t = std::to_string(z + dz) + "/" + std::to_string(centre_.x << dz) + "/" +
                          std::to_string(centre_.y << dz);
    EXPECT_EQ(Get("/tiles/dem/" + t + ".png").status, 204) << t;
    EXPECT_EQ(Get("/tiles/mesh/" + t + ".glb").status, 204) << t;
  }
  EXPECT_EQ(service_->cache_bytes(), bytes);
  EXPECT_EQ(service_->cache_entries(), entries);
}

TEST_F(HandlerTest, OutsideTheBoundsIs204AndJunkIs400) {
  EXPECT_EQ(Get("/tiles/dem/21/0/0.png").status, 204);
  EXPECT_EQ(Get("/tiles/dem/31/0/0.png").status, 400);
  EXPECT_EQ(Get("/tiles/dem/2/4/0.png").status, 400);
  EXPECT_EQ(Get("/tiles/dem/-1/0/0.png").status, 400);
  EXPECT_EQ(Get("/tiles/dem/99999999999999999999/0/0.png").status, 400);
  EXPECT_EQ(Get("/tiles/dem/%2e%2e/0/0.png").status, 400);
  EXPECT_EQ(Get("/tiles/dem/1/0/0.jpg").status, 404);
  EXPECT_EQ(Get(TilePath(centre_, "png") + "?encoding=lerc").status, 400);
  HttpResponse r = Get("/no/such/route");
  EXPECT_EQ(r.status, 404);
  json e = json::parse(*r.body);
  EXPECT_EQ(e["error"]["status"], 404);
  HttpRequest post{"POST", "/api/v1/site", {}};
  EXPECT_EQ(HandleRequest(post, ctx_).status, 405);
  HttpRequest options{"OPTIONS", "/tiles/dem/1/0/0.png", {}};
  HttpResponse pre = HandleRequest(options, ctx_);
  EXPECT_EQ(pre.status, 204);
  EXPECT_EQ(HeaderOf(pre, "Access-Control-Allow-Origin"), "*");
}

TEST_F(HandlerTest, VersionsChangesDiffAndVerify) {
  HttpResponse r = Get("/api/v1/versions?limit=1");
  ASSERT_EQ(r.status, 200);
  json page = json::parse(*r.body);
  ASSERT_EQ(page["versions"].size(), 1u);
  EXPECT_EQ(page["versions"][0]["id"], 1);
  EXPECT_EQ(page["next_after"], 1);
  page = json::parse(*Get("/api/v1/versions?after=1").body);
  ASSERT_EQ(page["versions"].size(), 1u);
  EXPECT_TRUE(page["next_after"].is_null());
  EXPECT_EQ(Get("/api/v1/versions?limit=0").status, 400);

  json v = json::parse(*Get("/api/v1/versions/2").body);
  EXPECT_EQ(v["parent"], 1);
  EXPECT_EQ(v["vehicle"], "test-rov");
  EXPECT_EQ(v["parameters"]["k"], 1);
  EXPECT_EQ(v["hash"].get<std::string>().size(), 64u);
  EXPECT_EQ(Get("/api/v1/versions/9").status, 404);
  EXPECT_EQ(Get("/api/v1/versions/x").status, 400);

  json ch = json::parse(*Get("/api/v1/versions/2/changes").body);
  bool has_centre = false;
  for (const auto& t : ch["changed"]["dem"])
    has_centre = has_centre || (t[0] == centre_.z && t[1] == centre_.x && t[2] == centre_.y);
  EXPECT_TRUE(has_centre);

  json d = json::parse(*Get("/api/v1/diff?from=1&to=2").body);
  EXPECT_GT(d["cut_m3"].get<double>(), 0.5 * 144 * 0.8);  // ~1 m over ~12 x 12 m, less edges
  EXPECT_LT(d["fill_m3"].get<double>(), 1.0);
  EXPECT_FALSE(d["changed_tiles"].empty());
  EXPECT_EQ(Get("/api/v1/diff?from=1").status, 400);

  HttpResponse dt = Get("/tiles/diff/" + centre_.ToString() + ".f32?from=1&to=2");
  ASSERT_EQ(dt.status, 200);
  const auto dz = Floats(*dt.body);
  const auto a = Floats(*Get(TilePath(centre_, "f32") + "?v=1").body);
  const auto b = Floats(*Get(TilePath(centre_, "f32") + "?v=2").body);
  for (size_t k = 0; k < dz.size(); k += 97) {
    if (std::isnan(a[k]) || std::isnan(b[k])) {
      EXPECT_TRUE(std::isnan(dz[k]));
    } else {
      EXPECT_FLOAT_EQ(dz[k], b[k] - a[k]);
    }
  }
  HttpResponse dp = Get("/tiles/diff/" + centre_.ToString() + ".png?from=1&to=2");
  ASSERT_EQ(dp.status, 200);
  EXPECT_EQ(dp.body->substr(1, 3), "PNG");

  json ver = json::parse(*Get("/api/v1/verify").body);
  EXPECT_TRUE(ver["ok"].get<bool>()) << ver.dump();
  EXPECT_EQ(ver["versions_checked"], 2);
}

TEST_F(HandlerTest, TokensProtectReadsWhenConfigured) {
  const fs::path file = *dir_ / "tokens.json";
  auto reader = AddToken(file.string(), "auditor", Role::kRead);
  ASSERT_TRUE(reader.ok());
  auto tf = ReadTokenFile(file.string());
  ASSERT_TRUE(tf.ok());
  tf->read = ReadAccess::kToken;
  auth_ = Auth(*tf);
  const std::string path = TilePath(centre_, "png");
  HttpResponse r = Get(path);
  EXPECT_EQ(r.status, 401);
  EXPECT_EQ(HeaderOf(r, "WWW-Authenticate"), "Bearer realm=\"strata\"");
  EXPECT_EQ(Get(path, {{"authorization", "Bearer wrong"}}).status, 401);
  EXPECT_EQ(Get(path, {{"authorization", "Bearer " + *reader}}).status, 200);
  EXPECT_EQ(Get("/healthz").status, 200);  // health stays open for probes
  // A WebSocket ticket needs a token, and names no secret.
  HttpRequest t{"POST", "/api/v1/ws-ticket", {}};
  EXPECT_EQ(HandleRequest(t, ctx_).status, 401);
  t.headers["authorization"] = "Bearer " + *reader;
  HttpResponse ticket = HandleRequest(t, ctx_);
  ASSERT_EQ(ticket.status, 200);
  const std::string tk = json::parse(*ticket.body)["ticket"];
  EXPECT_TRUE(tickets_.Redeem(tk).has_value());
  EXPECT_FALSE(tickets_.Redeem(tk).has_value());
}

TEST_F(HandlerTest, MetricsCountRoutesNotPaths) {
  Get(TilePath(centre_, "png"));
  Get("/no/such/route");
  // The handler leaves recording to the session; the route label is what it records.
  EXPECT_EQ(Get(TilePath(centre_, "png")).route, "/tiles/dem/{z}/{x}/{y}");
  EXPECT_EQ(Get("/no/such/route").route, "unmatched");
  HttpResponse m = Get("/metrics");
  EXPECT_EQ(m.status, 200);
  EXPECT_NE(HeaderOf(m, "Content-Type").find("version=0.0.4"), std::string::npos);
}

}  // namespace
}  // namespace strata::server
