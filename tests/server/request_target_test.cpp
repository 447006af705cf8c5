// Request-target and tile path parsing: traversal, junk and overflow are 4xx, good paths
// decode (DESIGN.md section 8, "bad input gets 4xx").
#include "strata/server/request_target.h"

#include <gtest/gtest.h>

#include <array>
#include <string>

namespace strata::server {
namespace {

constexpr std::array<std::string_view, 3> kDem = {"png", "tif", "f32"};

ErrorCode CodeOf(std::string_view target) {
  auto r = ParseTarget(target);
  EXPECT_FALSE(r.ok()) << target;
  return r.ok() ? ErrorCode::kInternal : r.error().code;
}

TEST(ParseTarget, DecodesSegmentsAndQuery) {
  auto t = ParseTarget("/tiles/dem/3/4/2.png?v=7&encoding=terrarium");
  ASSERT_TRUE(t.ok()) << t.error().message;
  EXPECT_EQ(t->segments, (std::vector<std::string>{"tiles", "dem", "3", "4", "2.png"}));
  EXPECT_FALSE(t->trailing_slash);
  EXPECT_EQ(t->Get("v"), "7");
  EXPECT_EQ(t->Get("encoding"), "terrarium");
  EXPECT_EQ(t->Get("missing"), std::nullopt);
}

TEST(ParseTarget, PercentDecodingAndPlus) {
  auto t = ParseTarget("/a%20b/c+d/%41%7e?q=x+y%2By&flag&p=a%2Fb%3D");
  ASSERT_TRUE(t.ok()) << t.error().message;
  // '+' stays '+' in the path and is a space in the query.
  EXPECT_EQ(t->segments, (std::vector<std::string>{"a b", "c+d", "A~"}));
  EXPECT_EQ(t->Get("q"), "x y+y");
  EXPECT_EQ(t->Get("flag"), "");
  EXPECT_EQ(t->Get("p"), "a/b=");  // '/' and '=' may be encoded in a query value
}

TEST(ParseTarget, RootTrailingSlashAndEmptyQuery) {
  auto root = ParseTarget("/");
  ASSERT_TRUE(root.ok());
  EXPECT_TRUE(root->segments.empty());
  EXPECT_FALSE(root->trailing_slash);
  auto slash = ParseTarget("/api/v1/");
  ASSERT_TRUE(slash.ok());
  EXPECT_EQ(slash->segments, (std::vector<std::string>{"api", "v1"}));
  EXPECT_TRUE(slash->trailing_slash);
  auto empty_query = ParseTarget("/healthz?");
  ASSERT_TRUE(empty_query.ok());
  EXPECT_TRUE(empty_query->query.empty());
  auto query_slash = ParseTarget("/x?next=/a/b?c");
  ASSERT_TRUE(query_slash.ok());
  EXPECT_EQ(query_slash->Get("next"), "/a/b?c");
}

TEST(ParseTarget, RejectsTraversal) {
  for (const char* bad :
       {"/../x", "/a/../b", "/a/..", "/./a", "/a/.", "/a/%2e%2e/b", "/a/%2E%2e/", "/a/.%2e/",
        "/a/%2e./", "/a/%2E/", "/a/%2fetc%2fpasswd", "/a/%2F", "/a/..%2f..%2fb", "/a/%5c..",
        "/a/..%5c", "/a/%c0%ae%c0%ae/b", "/a/%e0%80%ae"}) {
    EXPECT_EQ(CodeOf(bad), ErrorCode::kInvalidArgument) << bad;
  }
}

TEST(ParseTarget, RejectsBadEscapesAndControls) {
  for (const char* bad : {"/a%00b", "/a?x=%00", "/%zz", "/%4", "/a%", "/a%g0", "/a?k=%4", "/%0a",
                          "/%0D%0Aset-cookie:x", "/%7f", "/a?x=%ff"}) {
    EXPECT_EQ(CodeOf(bad), ErrorCode::kInvalidArgument) << bad;
  }
  // Raw bytes outside pchar.
  for (std::string bad : {"/a b", "/a\tb", "/a\\b", "/a\"b", "/a<b>", "/a{b}", "/a|b", "/a^b",
                          "/a`b", "/\xc3\xa9", "/a?x=\x01", "/a?x= y"}) {
    EXPECT_EQ(CodeOf(bad), ErrorCode::kInvalidArgument) << bad;
  }
  EXPECT_EQ(CodeOf(std::string("/a\0b", 4)), ErrorCode::kInvalidArgument);
}

TEST(ParseTarget, RejectsJunkShapes) {
  for (const char* bad : {"", "a/b", "http://host/x", "*", "//", "/a//b", "//a", "/a#frag",
                          "/a?x=1#f", "/a?x=1&&y=2", "/a?x=1&", "/a?&x", "/a?=v",
                          "/a?%20=v&=", "/a?x=1&x=2", "/a?x=1&%78=2", "/a?x+y=1&x%20y=2"}) {
    EXPECT_EQ(CodeOf(bad), ErrorCode::kInvalidArgument) << bad;
  }
}

TEST(ParseTarget, Limits) {
  std::string long_target = "/" + std::string(kMaxTargetBytes - 1, 'a');
  EXPECT_TRUE(ParseTarget(long_target).ok());
  EXPECT_EQ(CodeOf(long_target + "a"), ErrorCode::kInvalidArgument);

  std::string segments;
  for (std::size_t i = 0; i < kMaxPathSegments; ++i) segments += "/s";
  EXPECT_TRUE(ParseTarget(segments).ok());
  EXPECT_EQ(CodeOf(segments + "/s"), ErrorCode::kInvalidArgument);

  std::string query = "/q?";
  for (std::size_t i = 0; i < kMaxQueryParams; ++i) query += "k" + std::to_string(i) + "=1&";
  query.pop_back();
  auto ok = ParseTarget(query);
  ASSERT_TRUE(ok.ok()) << ok.error().message;
  EXPECT_EQ(ok->query.size(), kMaxQueryParams);
  EXPECT_EQ(CodeOf(query + "&extra=1"), ErrorCode::kInvalidArgument);
}

TEST(ParseTarget, ErrorsDoNotEchoTheTarget) {
  auto r = ParseTarget("/ws?token=s3cr3t-token-value&token=again");
  ASSERT_FALSE(r.ok());
  EXPECT_EQ(r.error().message.find("s3cr3t"), std::string::npos) << r.error().message;
}

TEST(ParseTilePath, GoodTiles) {
  auto t = ParseTilePath("0", "0", "0.png", kDem);
  ASSERT_TRUE(t.ok()) << t.error().message;
  EXPECT_EQ(t->tile, (TileId{0, 0, 0}));
  EXPECT_EQ(t->extension, "png");
  auto deep = ParseTilePath("30", "1073741823", "1073741823.f32", kDem);
  ASSERT_TRUE(deep.ok()) << deep.error().message;
  EXPECT_EQ(deep->tile, (TileId{30, (1 << 30) - 1, (1 << 30) - 1}));
  EXPECT_EQ(deep->extension, "f32");
  auto mid = ParseTilePath("17", "62340", "48900.tif", kDem);
  ASSERT_TRUE(mid.ok());
  EXPECT_EQ(mid->tile, (TileId{17, 62340, 48900}));
}

TEST(ParseTilePath, MalformedIs400) {
  const std::array<std::array<const char*, 3>, 16> cases = {{
      {"-1", "0", "0.png"},
      {"1", "-0", "0.png"},
      {"+1", "0", "0.png"},
      {"1", "0", "-1.png"},
      {"", "0", "0.png"},
      {"1", "", "0.png"},
      {"1", "0", ".png"},
      {"01", "0", "0.png"},
      {"1", "00", "0.png"},
      {"1", "0", "01.png"},
      {"1 ", "0", "0.png"},
      {"0x1", "0", "0.png"},
      {"1e1", "0", "0.png"},
      {"1.0", "0", "0.png"},
      {"1", "0", "a.png"},
      {"٣", "0", "0.png"},
  }};
  for (const auto& [z, x, y] : cases) {
    auto r = ParseTilePath(z, x, y, kDem);
    ASSERT_FALSE(r.ok()) << z << "/" << x << "/" << y;
    EXPECT_EQ(r.error().code, ErrorCode::kInvalidArgument) << z << "/" << x << "/" << y;
  }
  // Malformed wins over out of range, whichever field comes first.
  auto both = ParseTilePath("99999999999999999999", "x", "0.png", kDem);
  ASSERT_FALSE(both.ok());
  EXPECT_EQ(both.error().code, ErrorCode::kInvalidArgument);
}

TEST(ParseTilePath, OutsideTheMatrixIs404) {
  const std::array<std::array<const char*, 3>, 10> cases = {{
      {"99999999999999999999", "0", "0.png"},
      {"0", "99999999999999999999", "0.png"},
      {"0", "0", "18446744073709551616.png"},
      {"4294967296", "0", "0.png"},
      {"2147483648", "0", "0.png"},
      {"31", "0", "0.png"},
      {"1", "2", "0.png"},  // x = 2^z
      {"1", "0", "2.png"},
      {"30", "1073741824", "0.png"},
      {"0", "1", "0.png"},
  }};
  for (const auto& [z, x, y] : cases) {
    auto r = ParseTilePath(z, x, y, kDem);
    ASSERT_FALSE(r.ok()) << z << "/" << x << "/" << y;
    EXPECT_EQ(r.error().code, ErrorCode::kInvalidArgument) << z << "/" << x << "/" << y;
  }
}

TEST(ParseTilePath, ExtensionMustBeServed) {
  for (const char* y : {"0", "0.", "0.jpg", "0.PNG", "0.png.png", "0.png%00"}) {
    auto r = ParseTilePath("0", "0", y, kDem);
    ASSERT_FALSE(r.ok()) << y;
    EXPECT_EQ(r.error().code, ErrorCode::kNotFound) << y;
  }
  constexpr std::array<std::string_view, 1> kMesh = {"glb"};
  EXPECT_TRUE(ParseTilePath("2", "1", "3.glb", kMesh).ok());
  EXPECT_FALSE(ParseTilePath("2", "1", "3.png", kMesh).ok());
}

TEST(ParseTilePath, FromAParsedTarget) {
  auto t = ParseTarget("/tiles/dem/%31%32/1/2.png?v=3");
  ASSERT_TRUE(t.ok());
  ASSERT_EQ(t->segments.size(), 5u);
  auto tile = ParseTilePath(t->segments[2], t->segments[3], t->segments[4], kDem);
  ASSERT_TRUE(tile.ok()) << tile.error().message;
  EXPECT_EQ(tile->tile, (TileId{12, 1, 2}));
}

}  // namespace
}  // namespace strata::server

namespace strata::server {
namespace {

Result<TileRoute> Route(const std::string& target) {
  auto t = ParseTarget(target);
  EXPECT_TRUE(t.ok()) << target;
  return ParseTileRoute(*t);
}

TEST(ParseTileRoute, LayersAndTheirQueries) {
  auto dem = Route("/tiles/dem/3/4/2.png?v=7&encoding=mapbox&other=1");
  ASSERT_TRUE(dem.ok()) << dem.error().message;
  EXPECT_EQ(dem->layer, TileLayer::kDem);
  EXPECT_EQ(dem->request.tile, (TileId{3, 4, 2}));
  EXPECT_EQ(dem->version, 7);
  EXPECT_TRUE(dem->mapbox);
  auto latest = Route("/tiles/mesh/3/4/2.glb?v=latest");
  ASSERT_TRUE(latest.ok());
  EXPECT_EQ(latest->layer, TileLayer::kMesh);
  EXPECT_FALSE(latest->version);
  auto diff = Route("/tiles/diff/3/4/2.f32?from=1&to=5");
  ASSERT_TRUE(diff.ok());
  EXPECT_EQ(diff->from, 1);
  EXPECT_EQ(diff->to, 5);
  EXPECT_EQ(Route("/tiles/dsm/3/4/2.png").error().code, ErrorCode::kNotFound);
  EXPECT_EQ(Route("/tiles/mesh/3/4/2.png").error().code, ErrorCode::kNotFound);
}

TEST(ParseTileRoute, ErrorsNameTheField) {
  for (const auto& [target, field] : std::vector<std::pair<std::string, std::string>>{
           {"/tiles/dem/31/0/0.png", "tile z"},
           {"/tiles/dem/3/8/0.png", "tile x"},
           {"/tiles/dem/3/0/9223372036854775808.png", "tile y"},
           {"/tiles/dem/3/0/0.png?v=1.5", "'v'"},
           {"/tiles/dem/3/0/0.png?encoding=lerc", "encoding"},
           {"/tiles/diff/3/0/0.png?from=1", "from and to"},
           {"/tiles/diff/3/0/0.png?from=1&to=x", "from and to"}}) {
    auto r = Route(target);
    ASSERT_FALSE(r.ok()) << target;
    EXPECT_EQ(r.error().code, ErrorCode::kInvalidArgument) << target;
    EXPECT_NE(r.error().message.find(field), std::string::npos) << target << r.error().message;
  }
}

}  // namespace
}  // namespace strata::server
