// IsValid of the product options (ProductOptions, DemOptions, VolumeOptions): the defaults
// pass, a bad value (a NaN where a double is checked) is refused naming its field, and the
// library's entry points refuse what IsValid refuses.
#include <gtest/gtest.h>

#include <cmath>
#include <limits>
#include <string>

#include "../options_check.h"
#include "strata/mapping/dem_pyramid.h"
#include "strata/mapping/products.h"
#include "strata/mapping/volumes.h"

namespace strata::mapping {
namespace {

using ::strata::testing::ExpectValid;
using ::strata::testing::kNaN;

TEST(OptionsValid, DefaultsAreValid) {
  ExpectValid(ProductOptions{});
  ExpectValid(DemOptions{});
  ExpectValid(VolumeOptions{});
  DemOptions big;
  big.tile_px = 512;  // strata export tiles --tile-size 512
  ExpectValid(big);
}

TEST(OptionsValid, DemOptions) {
  DemOptions o;
  o.tile_px = 300;  // strata export tiles --tile-size: 256 or 512
  EXPECT_REFUSED(o, "tile_px must be 256 or 512");
  o = {};
  o.sounding_sigma_m = kNaN;
  EXPECT_REFUSED(o, "sounding_sigma_m");
  o = {};
  o.min_weight = -1;
  EXPECT_REFUSED(o, "min_weight");
  // ExportDemCog refuses it before looking at the surface.
  o = {};
  o.sounding_sigma_m = 0;
  const SiteFrame frame(Geodetic{40.7, -8.1, 52.0});
  auto r = ExportDemCog(Heightmap{}, frame, "EPSG:32629", "", "/nonexistent/dem.tif", o);
  ASSERT_FALSE(r.ok());
  EXPECT_EQ(r.error().code, ErrorCode::kInvalidArgument);
  EXPECT_NE(r.error().message.find("sounding_sigma_m"), std::string::npos) << r.error().message;
}

TEST(OptionsValid, ProductOptions) {
  ProductOptions o;
  o.margin_cells = 4;  // less than the surface filters reach
  EXPECT_REFUSED(o, "margin_cells");
  o = {};
  o.mesh_levels = -1;
  EXPECT_REFUSED(o, "mesh_levels");
  o = {};
  o.dem.sounding_sigma_m = kNaN;
  EXPECT_REFUSED(o, "dem: sounding_sigma_m");
  o = {};
  o.mesh.min_weight = 0;
  EXPECT_REFUSED(o, "mesh: min_weight");
  // Without mesh levels the mesh settings are not used.
  o.mesh_levels = 0;
  ExpectValid(o);
}

TEST(OptionsValid, VolumeOptions) {
  VolumeOptions o;
  o.lod_sigmas = -1;  // strata diff --lod: >= 0
  EXPECT_REFUSED(o, "lod_sigmas");
  o.lod_sigmas = kNaN;
  EXPECT_REFUSED(o, "lod_sigmas");
  o = {};
  o.sounding_sigma_m = 0;
  EXPECT_REFUSED(o, "sounding_sigma_m");
  o.sounding_sigma_m = kNaN;
  EXPECT_REFUSED(o, "sounding_sigma_m");
}

}  // namespace
}  // namespace strata::mapping
