#include "strata/mapping/frames.h"

#include <gtest/gtest.h>

#include <cmath>

#include "strata/mapping/site_frame.h"

namespace strata::mapping {
namespace {

TEST(Frames, NedToEnuSwapsAxesAndFlipsDown) {
  const Eigen::Vector3d p_ned(1.0, 2.0, 3.0);  // 1 m north, 2 m east, 3 m down
  const Eigen::Vector3d p_enu = NedToEnu(p_ned);
  EXPECT_EQ(p_enu, Eigen::Vector3d(2.0, 1.0, -3.0));
  EXPECT_EQ(EnuToNed(p_enu), p_ned);
}

TEST(Frames, HeadingEastPointsBodyForwardAlongMapX) {
  // Yaw 90 deg (heading east): body x (forward) is east = map x; body z (down) is map -z.
  const auto q_ned_body = QuatFromRollPitchYaw(0, 0, M_PI / 2);
  const auto q_map_body = NedToEnu(q_ned_body);
  EXPECT_TRUE((q_map_body * Eigen::Vector3d::UnitX()).isApprox(Eigen::Vector3d::UnitX(), 1e-12));
  EXPECT_TRUE((q_map_body * Eigen::Vector3d::UnitZ()).isApprox(-Eigen::Vector3d::UnitZ(), 1e-12));
  // Body y (starboard) points south when heading east.
  EXPECT_TRUE((q_map_body * Eigen::Vector3d::UnitY()).isApprox(-Eigen::Vector3d::UnitY(), 1e-12));
  EXPECT_TRUE(EnuToNed(q_map_body).isApprox(q_ned_body, 1e-12));
}

TEST(Frames, RollToStarboardTiltsStarboardDown) {
  const auto q_ned_body = QuatFromRollPitchYaw(0.1, 0, 0);  // heading north, roll 0.1 rad
  const Eigen::Vector3d y_ned = q_ned_body * Eigen::Vector3d::UnitY();
  EXPECT_NEAR(y_ned.z(), std::sin(0.1), 1e-12);  // starboard goes down (positive z in NED)
}

TEST(SiteFrame, GeodeticRoundTripAndMetricScale) {
  const SiteFrame site({40.7, -8.1, 52.0});
  const Eigen::Vector3d p(125.0, -90.0, -27.0);
  const Geodetic g = site.ToGeodetic(p);
  EXPECT_TRUE(site.ToEnu(g).isApprox(p, 1e-9));
  // One arc-minute of latitude at 40.7 deg on WGS84: meridian radius M = a(1-e^2)/(1-e^2
  // sin^2 phi)^1.5 gives 1,850.80 m.
  const Eigen::Vector3d north = site.ToEnu({40.7 + 1.0 / 60.0, -8.1, 52.0});
  EXPECT_NEAR(north.y(), 1850.80, 0.05);
  EXPECT_NEAR(north.x(), 0.0, 1e-6);
}

}  // namespace
}  // namespace strata::mapping
