// WebSocket messages: subscribe parsing and validation, Wants() against tiles inside and
// outside a bbox and zoom range, and the server's message shapes (DESIGN.md section 8).
#include "strata/core/ws_messages.h"

#include <gtest/gtest.h>

#include <array>
#include <cmath>
#include <nlohmann/json.hpp>

namespace strata::server {
namespace {
using nlohmann::json;

constexpr std::array<std::string_view, 3> kLayers = {"dem", "mesh", "diff"};

// The tile of zoom z containing a lon/lat point.
TileId At(double lon, double lat, int z) {
  double x, y;
  LonLatToMercator(lon, lat, x, y);
  return TileAt(x, y, z);
}

Subscription Sub(std::string_view text) {
  auto m = ParseClientMessage(text, kLayers);
  EXPECT_TRUE(m.ok()) << text << ": " << (m.ok() ? "" : m.error().message);
  if (!m.ok()) return {};
  EXPECT_EQ(m->type, ClientMessageType::kSubscribe);
  return m->subscription;
}

TEST(ParseClientMessage, FullSubscribe) {
  const Subscription s = Sub(
      R"({"type":"subscribe","layers":["mesh","dem"],"bbox":[-8.2,40.6,-8.0,40.8],"zooms":[10,18]})");
  EXPECT_EQ(s.layers, (std::vector<std::string>{"dem", "mesh"}));
  EXPECT_DOUBLE_EQ(s.west_deg, -8.2);
  EXPECT_DOUBLE_EQ(s.south_deg, 40.6);
  EXPECT_DOUBLE_EQ(s.east_deg, -8.0);
  EXPECT_DOUBLE_EQ(s.north_deg, 40.8);
  EXPECT_EQ(s.min_zoom, 10);
  EXPECT_EQ(s.max_zoom, 18);
}

TEST(ParseClientMessage, DefaultsAreEverything) {
  const Subscription s = Sub(R"({"type":"subscribe"})");
  EXPECT_TRUE(s.layers.empty());
  EXPECT_EQ(s.min_zoom, 0);
  EXPECT_EQ(s.max_zoom, kMaxZoom);
  for (std::string_view layer : kLayers) EXPECT_TRUE(s.WantsLayer(layer));
  for (const TileId& t : {TileId{0, 0, 0}, TileId{30, 0, 0},
                          TileId{30, (1 << 30) - 1, (1 << 30) - 1}, TileId{12, 2047, 1500}}) {
    EXPECT_TRUE(s.Wants("dem", t)) << t.ToString();
  }
  // The whole world given explicitly, with poles, is clamped, not refused.
  const Subscription world = Sub(R"({"type":"subscribe","bbox":[-180,-90,180,90]})");
  EXPECT_DOUBLE_EQ(world.north_deg, kMaxMercatorLat_deg);
  EXPECT_TRUE(world.Wants("dem", {5, 0, 0}));
  EXPECT_TRUE(world.Wants("dem", {5, 31, 31}));
}

TEST(ParseClientMessage, Ping) {
  auto m = ParseClientMessage(R"({"type":"ping"})", kLayers);
  ASSERT_TRUE(m.ok());
  EXPECT_EQ(m->type, ClientMessageType::kPing);
  EXPECT_FALSE(ParseClientMessage(R"({"type":"ping","x":1})", kLayers).ok());
}

TEST(ParseClientMessage, BadMessagesAreErrors) {
  for (const char* bad : {
           "",
           "not json",
           "[]",
           "\"subscribe\"",
           "{}",
           R"({"type":1})",
           R"({"type":"unsubscribe"})",
           R"({"type":"subscribe","zoom":[1,2]})",  // typo: unknown field
           R"({"type":"subscribe","layers":[]})",
           R"({"type":"subscribe","layers":"dem"})",
           R"({"type":"subscribe","layers":["dem","dem"]})",
           R"({"type":"subscribe","layers":["DEM"]})",
           R"({"type":"subscribe","layers":["tiles"]})",
           R"({"type":"subscribe","layers":[1]})",
           R"({"type":"subscribe","bbox":[0,0,1]})",
           R"({"type":"subscribe","bbox":[0,0,1,1,1]})",
           R"({"type":"subscribe","bbox":[0,"0",1,1]})",
           R"({"type":"subscribe","bbox":[-181,0,1,1]})",
           R"({"type":"subscribe","bbox":[0,0,180.5,1]})",
           R"({"type":"subscribe","bbox":[0,-91,1,1]})",
           R"({"type":"subscribe","bbox":[0,2,1,1]})",
           R"({"type":"subscribe","bbox":[0,0,1e999,1]})",
           R"({"type":"subscribe","bbox":null})",
           R"({"type":"subscribe","zooms":[3]})",
           R"({"type":"subscribe","zooms":[5,4]})",
           R"({"type":"subscribe","zooms":[-1,4]})",
           R"({"type":"subscribe","zooms":[0,31]})",
           R"({"type":"subscribe","zooms":[0,1.5]})",
           R"({"type":"subscribe","zooms":[0,18446744073709551615]})",
           R"({"type":"subscribe","zooms":["0","1"]})",
           R"({"type":"subscribe"} trailing)",
       }) {
    auto m = ParseClientMessage(bad, kLayers);
    EXPECT_FALSE(m.ok()) << bad;
    if (!m.ok()) {
      EXPECT_EQ(m.error().code, ErrorCode::kInvalidArgument) << bad;
    }
  }
  std::string big = R"({"type":"subscribe","layers":["dem"]})";
  big += std::string(kMaxWsMessageBytes, ' ');
  EXPECT_FALSE(ParseClientMessage(big, kLayers).ok());
}

TEST(Subscription, WantsTilesInsideTheBboxOnly) {
  // A mine around 40.7 N, 8.1 W (DESIGN.md section 2).
  const Subscription s =
      Sub(R"({"type":"subscribe","layers":["dem"],"bbox":[-8.2,40.6,-8.0,40.8],"zooms":[10,18]})");
  EXPECT_TRUE(s.Wants("dem", At(-8.1, 40.7, 15)));
  EXPECT_TRUE(s.Wants("dem", At(-8.19, 40.61, 18)));  // inside, near a corner
  EXPECT_TRUE(s.Wants("dem", At(-8.01, 40.79, 10)));
  EXPECT_FALSE(s.Wants("dem", At(-8.3, 40.7, 15)));   // west of it
  EXPECT_FALSE(s.Wants("dem", At(-7.9, 40.7, 15)));   // east
  EXPECT_FALSE(s.Wants("dem", At(-8.1, 40.9, 15)));   // north
  EXPECT_FALSE(s.Wants("dem", At(-8.1, 40.5, 15)));   // south
  EXPECT_FALSE(s.Wants("dem", At(150, -30, 15)));     // other side of the world
  EXPECT_FALSE(s.Wants("mesh", At(-8.1, 40.7, 15)));  // layer not subscribed
  EXPECT_FALSE(s.Wants("dem", At(-8.1, 40.7, 9)));    // zoom below
  EXPECT_FALSE(s.Wants("dem", At(-8.1, 40.7, 19)));   // zoom above
  EXPECT_FALSE(s.Wants("dem", {31, 0, 0}));           // invalid tiles
  EXPECT_FALSE(s.Wants("dem", {15, -1, 0}));
  EXPECT_FALSE(s.Wants("dem", {10, 1024, 0}));
  // At a low zoom, the big tile holding the bbox is wanted, its neighbours are not.
  const TileId holder = At(-8.1, 40.7, 10);
  EXPECT_TRUE(s.Wants("dem", holder));
  EXPECT_FALSE(s.Wants("dem", {10, holder.x + 2, holder.y}));
  EXPECT_FALSE(s.Wants("dem", {10, holder.x, holder.y - 2}));
}

TEST(Subscription, EveryTileOfTheRangeMatchesBruteForce) {
  // Closed-rectangle intersection against the tile bounds, checked over a full range.
  const Subscription s = Sub(R"({"type":"subscribe","bbox":[10,-20,40,15],"zooms":[4,4]})");
  int wanted = 0;
  for (int x = 0; x < 16; ++x) {
    for (int y = 0; y < 16; ++y) {
      const MercatorRect r = TileBounds({4, x, y});
      double lon0, lat0, lon1, lat1;
      MercatorToLonLat(r.x0, r.y0, lon0, lat0);
      MercatorToLonLat(r.x1, r.y1, lon1, lat1);
      const bool expect = lon0 <= 40 && lon1 >= 10 && lat0 <= 15 && lat1 >= -20;
      EXPECT_EQ(s.Wants("diff", {4, x, y}), expect) << x << "," << y;
      wanted += expect;
    }
  }
  // Analytic: 22.5 deg per column, x 8 covers lon 0..22.5 and x 9 22.5..45; rows 7 and 8
  // cover lat 0..21.9 and -21.9..0. So 2 x 2 tiles.
  EXPECT_EQ(wanted, 4);
}

TEST(Subscription, AcrossTheAntimeridian) {
  const Subscription s = Sub(R"({"type":"subscribe","bbox":[170,-10,-170,10],"zooms":[3,3]})");
  EXPECT_TRUE(s.Wants("dem", At(175, 0, 3)));
  EXPECT_TRUE(s.Wants("dem", At(-175, 0, 3)));
  EXPECT_FALSE(s.Wants("dem", At(0, 0, 3)));
  EXPECT_FALSE(s.Wants("dem", At(90, 0, 3)));
}

TEST(Subscription, PointBboxTouchesItsTile) {
  const Subscription s = Sub(R"({"type":"subscribe","bbox":[-8.1,40.7,-8.1,40.7]})");
  EXPECT_TRUE(s.Wants("dem", At(-8.1, 40.7, 20)));
  EXPECT_FALSE(s.Wants("dem", {20, At(-8.1, 40.7, 20).x + 1, At(-8.1, 40.7, 20).y}));
}

TEST(Messages, VersionUnfilteredAndFiltered) {
  const std::map<std::string, std::vector<TileId>> changed = {
      {"dem", {At(-8.1, 40.7, 15), At(100, 0, 15), {3, 1, 2}}},
      {"mesh", {At(-8.1, 40.7, 15)}},
  };
  const json all = json::parse(VersionMessage(42, changed, nullptr));
  EXPECT_EQ(all["type"], "version");
  EXPECT_EQ(all["id"], 42);
  ASSERT_EQ(all["changed"]["dem"].size(), 3u);
  EXPECT_EQ(all["changed"]["dem"][2], json::array({3, 1, 2}));
  EXPECT_EQ(all["changed"]["mesh"].size(), 1u);
  // "type" comes first, as in DESIGN.md.
  EXPECT_EQ(VersionMessage(1, {}, nullptr), R"({"type":"version","id":1,"changed":{}})");

  const Subscription s =
      Sub(R"({"type":"subscribe","layers":["dem"],"bbox":[-8.2,40.6,-8.0,40.8],"zooms":[10,18]})");
  const json some = json::parse(VersionMessage(43, changed, &s));
  EXPECT_EQ(some["id"], 43);
  ASSERT_EQ(some["changed"].size(), 1u) << some.dump();
  ASSERT_EQ(some["changed"]["dem"].size(), 1u);
  const TileId t = At(-8.1, 40.7, 15);
  EXPECT_EQ(some["changed"]["dem"][0], json::array({t.z, t.x, t.y}));
  // Nothing wanted: still a version message, so the client learns the id.
  const Subscription far = Sub(R"({"type":"subscribe","bbox":[150,-40,151,-39]})");
  EXPECT_EQ(VersionMessage(44, changed, &far), R"({"type":"version","id":44,"changed":{}})");
}

TEST(Messages, ResyncPosePongError) {
  EXPECT_EQ(ResyncMessage(7), R"({"type":"resync","version":7})");
  PoseUpdate p;
  p.vehicle = "rov-1";
  p.t_s = 1700000000.5;
  p.lon_deg = -8.1;
  p.lat_deg = 40.7;
  p.h_m = -12.25;
  p.enu_m = {1, 2, -3};
  p.q_xyzw = {0, 0, std::sqrt(0.5), std::sqrt(0.5)};
  const json j = json::parse(PoseMessage(p));
  EXPECT_EQ(j["type"], "pose");
  EXPECT_EQ(j["vehicle"], "rov-1");
  EXPECT_DOUBLE_EQ(j["t"].get<double>(), 1700000000.5);
  EXPECT_DOUBLE_EQ(j["lon"].get<double>(), -8.1);
  EXPECT_DOUBLE_EQ(j["lat"].get<double>(), 40.7);
  EXPECT_DOUBLE_EQ(j["h"].get<double>(), -12.25);
  EXPECT_EQ(j["enu"], json::array({1.0, 2.0, -3.0}));
  EXPECT_DOUBLE_EQ(j["q"][3].get<double>(), std::sqrt(0.5));
  EXPECT_TRUE(PoseMessage(p).starts_with(R"({"type":"pose","vehicle":"rov-1","t":)"));
  p.h_m = NAN;
  p.vehicle = "bad\xff";
  const json n = json::parse(PoseMessage(p));
  EXPECT_TRUE(n["h"].is_null());
  EXPECT_EQ(json::parse(PongMessage())["type"], "pong");
  const json e = json::parse(ErrorMessage("subscribe: \"bbox\" must be ..."));
  EXPECT_EQ(e["type"], "error");
  EXPECT_EQ(e["message"], "subscribe: \"bbox\" must be ...");
}

}  // namespace
}  // namespace strata::server
