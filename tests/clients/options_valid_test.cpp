// IsValid of the C++ client's options (ClientOptions, FetchOptions, WatchOptions): the
// defaults pass, a bad value (a NaN where a double is checked) is refused naming its
// field, and Client::Get refuses bad options without a connection.
#include <gtest/gtest.h>

#include <chrono>
#include <cmath>
#include <limits>
#include <string>

#include "../options_check.h"
#include "strata/client/client.h"
#include "strata/client/fetch.h"
#include "strata/client/watch.h"

namespace strata::client {
namespace {

using ::strata::testing::ExpectValid;
using ::strata::testing::kNaN;

using namespace std::chrono_literals;

FetchOptions Mirror() {
  FetchOptions o;
  o.out_dir = "mirror";
  return o;
}

TEST(OptionsValid, DefaultsAreValid) {
  ExpectValid(ClientOptions{});
  ExpectValid(WatchOptions{});
  ExpectValid(Mirror());  // out_dir has no default
  EXPECT_FALSE(FetchOptions{}.IsValid(nullptr));
  FetchOptions mesh = Mirror();
  mesh.layer = "mesh";
  mesh.format = "glb";
  ExpectValid(mesh);
}

TEST(OptionsValid, ClientOptions) {
  ClientOptions o;
  o.timeout = 0ms;  // strata fetch --timeout: > 0
  EXPECT_REFUSED(o, "timeout");
  o = {};
  o.token = "abc\r\nX-Evil: 1";
  EXPECT_REFUSED(o, "token");
  o = {};
  o.max_body_bytes = 0;
  EXPECT_REFUSED(o, "max_body_bytes");
  // Get refuses it before connecting.
  Client c(Endpoint{"127.0.0.1", "1", ""}, o);
  auto r = c.Get("/healthz");
  ASSERT_FALSE(r.ok());
  EXPECT_EQ(r.error().code, ErrorCode::kInvalidArgument);
  EXPECT_NE(r.error().message.find("max_body_bytes"), std::string::npos) << r.error().message;
}

TEST(OptionsValid, FetchOptions) {
  FetchOptions o = Mirror();
  o.layer = "dsm";
  EXPECT_REFUSED(o, "layer");
  o = Mirror();
  o.format = "glb";  // of a dem
  EXPECT_REFUSED(o, "format");
  o = Mirror();
  o.bbox = std::array<double, 4>{-8.2, kNaN, -8.0, 40.8};
  EXPECT_REFUSED(o, "bbox");
  o.bbox = std::array<double, 4>{-8.0, 40.6, -8.2, 40.8};  // west > east
  EXPECT_REFUSED(o, "bbox");
  o = Mirror();
  o.min_zoom = 19;
  o.max_zoom = 18;
  EXPECT_REFUSED(o, "min_zoom");
  o = Mirror();
  o.version = "12a";
  EXPECT_REFUSED(o, "version");
  o = Mirror();
  o.out_dir.clear();
  EXPECT_REFUSED(o, "out_dir");
  o = Mirror();
  o.max_tiles = 0;
  EXPECT_REFUSED(o, "max_tiles");
}

TEST(OptionsValid, WatchOptions) {
  WatchOptions o;
  o.bbox = std::array<double, 4>{kNaN, 40.6, -8.0, 40.8};
  EXPECT_REFUSED(o, "bbox");
  o.bbox = std::array<double, 4>{-8.2, 40.8, -8.0, 40.6};  // south > north
  EXPECT_REFUSED(o, "bbox");
  o.bbox = std::array<double, 4>{170, -10, -170, 10};  // across the antimeridian
  ExpectValid(o);
  o = {};
  o.zooms = std::array<int, 2>{5, 31};
  EXPECT_REFUSED(o, "zooms");
  o = {};
  o.layers = {"dem", "dem"};
  EXPECT_REFUSED(o, "layers");
  o = {};
  o.since = -1;
  EXPECT_REFUSED(o, "since");
  o = {};
  o.backoff_min = 0ms;
  EXPECT_REFUSED(o, "backoff_min");
  o = {};
  o.backoff_max = o.backoff_min - 1ms;
  EXPECT_REFUSED(o, "backoff_max");
  o = {};
  o.idle_timeout = 0ms;
  EXPECT_REFUSED(o, "idle_timeout");
}

}  // namespace
}  // namespace strata::client
