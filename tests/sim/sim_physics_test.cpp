// The simulator against analytic truth: ray casting, refraction, terrain, excavation.
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <fstream>
#include <random>

#include "strata/ingest/sound_speed.h"
#include "strata/sim/multibeam.h"
#include "strata/sim/terrain.h"
#include "strata/sim/trajectory.h"

namespace strata::sim {
namespace {

TerrainGrid Flat(double z) { return TerrainGrid(-100, -100, 0.5, 401, 401, static_cast<float>(z)); }

TEST(CastBeam, FlatFloorConstantSoundSpeed) {
  const auto floor = Flat(-20.0);
  const ingest::SoundSpeedProfile c1500;
  const Eigen::Vector3d origin(0, 0, -0.5);
  const BeamHit down = CastBeam(floor, c1500, 0.0, origin, {0, 0, -1}, 60);
  ASSERT_TRUE(down.hit);
  EXPECT_NEAR(down.range_m, 19.5, 1e-3);
  EXPECT_NEAR(down.twtt_s, 2 * 19.5 / 1500, 2e-6);
  EXPECT_NEAR(down.incidence_rad, 0.0, 1e-6);
  // 45 deg to the side: range 19.5 / cos 45, incidence 45 deg.
  const Eigen::Vector3d dir = Eigen::Vector3d(1, 0, -1).normalized();
  const BeamHit side = CastBeam(floor, c1500, 0.0, origin, dir, 60);
  ASSERT_TRUE(side.hit);
  EXPECT_NEAR(side.range_m, 19.5 * std::sqrt(2.0), 2e-3);
  EXPECT_NEAR(side.p_map.x(), 19.5, 2e-3);
  EXPECT_NEAR(side.incidence_rad, M_PI / 4, 1e-4);
  // Beyond the maximum range: no return.
  EXPECT_FALSE(CastBeam(floor, c1500, 0.0, origin, {0, 0, -1}, 10).hit);
}

TEST(CastBeam, VerticalTravelTimeThroughTheGradientLayer) {
  // c(z) = 1500 - 2 z over the top 10 m, then 1480: t = ln(1500/1480) / 2 + 10 / 1480.
  const ingest::SoundSpeedProfile ssp({0.0, 10.0}, {1500.0, 1480.0});
  const BeamHit hit = CastBeam(Flat(-20.0), ssp, 0.0, {0, 0, 0}, {0, 0, -1}, 60);
  ASSERT_TRUE(hit.hit);
  const double t = 0.5 * std::log(1500.0 / 1480.0) + 10.0 / 1480.0;
  EXPECT_NEAR(hit.twtt_s, 2 * t, 2e-7);
}

TEST(CastBeam, RefractedRayBendsTowardsTheVerticalAndInvertsExactly) {
  const ingest::SoundSpeedProfile ssp({0.0, 10.0}, {1500.0, 1480.0});
  const double beta0 = 60 * M_PI / 180;
  const Eigen::Vector3d dir(std::sin(beta0), 0, -std::cos(beta0));
  const BeamHit bent = CastBeam(Flat(-20.0), ssp, 0.0, {0, 0, 0}, dir, 100);
  const BeamHit straight =
      CastBeam(Flat(-20.0), ingest::SoundSpeedProfile(), 0.0, {0, 0, 0}, dir, 100);
  ASSERT_TRUE(bent.hit && straight.hit);
  // Speed falls with depth, so the ray steepens and lands short of the straight one.
  EXPECT_LT(bent.p_map.x(), straight.p_map.x() - 0.1);
  // Snell: sin(beta) / c is invariant; below 10 m the ray is straight at beta1 with
  // sin(beta1) = sin(beta0) * 1480 / 1500, so the last 10 m add 10 tan(beta1).
  const double beta1 = std::asin(std::sin(beta0) * 1480.0 / 1500.0);
  const ingest::RayPoint at10 = ingest::RayWalker(ssp, 0.0, beta0).At(10.0);
  EXPECT_NEAR(bent.p_map.x(), at10.horizontal_m + 10 * std::tan(beta1), 2e-3);
  // Circular arc in the gradient layer: dx = (cos b0 - cos b1) / (p g), g = -2 /s.
  const double p = std::sin(beta0) / 1500.0;
  EXPECT_NEAR(at10.horizontal_m, (std::cos(beta0) - std::cos(beta1)) / (p * -2.0), 1e-9);
  // Ingest's inversion of the travel time lands on the same point.
  const ingest::RayPoint back = ingest::PointAtTime(ssp, 0.0, beta0, bent.twtt_s / 2);
  EXPECT_NEAR(back.depth_m, 20.0, 2e-3);
  EXPECT_NEAR(back.horizontal_m, bent.p_map.x(), 2e-3);
}

TEST(MakePing, NoiselessPingOverAFlatFloorReconstructsTheFloor) {
  const auto floor = Flat(-15.0);
  const ingest::SoundSpeedProfile ssp({0.0, 10.0}, {1500.0, 1480.0});
  MultibeamNoise noise;
  std::mt19937_64 rng(1);
  const Eigen::Vector3d origin(0, 0, -0.5);
  // Sonar (x fwd, y stbd, z down) heading east: 180 deg about map x.
  const Eigen::Quaterniond q_map_sonar(Eigen::AngleAxisd(M_PI, Eigen::Vector3d::UnitX()));
  const auto ping = MakePing(floor, ssp, 0.0, origin, q_map_sonar, noise, true, 7, rng);
  ASSERT_EQ(ping.two_way_travel_time_s_size(), 256);
  int returned = 0;
  for (int b = 0; b < 256; ++b) {
    if (ping.quality(b) == 0) continue;
    ++returned;
    const double across = ping.across_angle_rad(b);
    const Eigen::Vector3d d = q_map_sonar * BeamDirection(across, 0);
    const double beta = std::acos(-d.z());
    const auto rp = ingest::PointAtTime(ssp, 0.5, beta, ping.two_way_travel_time_s(b) / 2);
    EXPECT_NEAR(rp.depth_m, 15.0, 5e-3) << "beam " << b;
  }
  EXPECT_EQ(returned, 256);  // 120 deg swath at 14.5 m: all within 60 m and 80 deg
}

TEST(MakePing, AcousticImageStrongestEchoIsTheBottom) {
  const auto floor = Flat(-15.0);
  const ingest::SoundSpeedProfile ssp({0.0, 10.0}, {1500.0, 1480.0});
  const Eigen::Quaterniond q_map_sonar(Eigen::AngleAxisd(M_PI, Eigen::Vector3d::UnitX()));
  MultibeamNoise noise;
  std::mt19937_64 rng_a(3), rng_b(3);
  const auto detections =
      MakePing(floor, ssp, 0.0, {0, 0, -0.5}, q_map_sonar, noise, true, 1, rng_a);
  noise.acoustic_image = true;
  const auto imaged = MakePing(floor, ssp, 0.0, {0, 0, -0.5}, q_map_sonar, noise, true, 1, rng_b);
  ASSERT_EQ(imaged.two_way_travel_time_s_size(), 0);  // the picking is left to ingest
  const auto& img = imaged.image();
  ASSERT_EQ(img.beams(), 256u);
  ASSERT_EQ(img.intensity_u8().size(), size_t{img.beams()} * img.bins());
  for (uint32_t b = 0; b < img.beams(); b += 15) {
    const auto* row =
        reinterpret_cast<const uint8_t*>(img.intensity_u8().data()) + size_t{b} * img.bins();
    const uint32_t best = std::max_element(row, row + img.bins()) - row;
    const double twtt = img.start_time_s() + best * img.bin_duration_s();
    EXPECT_NEAR(twtt, detections.two_way_travel_time_s(b), 1.5 * img.bin_duration_s()) << b;
  }
}

TEST(Terrain, RealDemBecomesAPitOfTheRequestedRelief) {
  // ../shared/data beside the project root (see its README); skipped where absent.
  const std::string path =
      std::string(STRATA_SOURCE_DIR) + "/../shared/data/terrain/pysheds_dem.tif";
  if (!std::ifstream(path)) GTEST_SKIP() << "shared data not found: " << path;
  auto g = LoadDemAsPit(path, 125, 90, 27, -2.0, 0.5);
  ASSERT_TRUE(g.ok()) << g.error().message;
  const auto [lo, hi] = std::minmax_element(g->values().begin(), g->values().end());
  // Relief scaled to 27 m below a top at -2 m; bilinear resampling onto the coarser site
  // grid can miss the single highest and lowest DEM cells by a little.
  EXPECT_LE(*hi, -2.0 + 1e-4);
  EXPECT_NEAR(*hi, -2.0, 0.5);
  EXPECT_GE(*lo, -29.0 - 1e-4);
  EXPECT_NEAR(*lo, -29.0, 0.5);
  EXPECT_EQ(g->nx(), 251);
  auto missing = LoadDemAsPit("/nonexistent.tif", 125, 90, 27, -1.0, 0.5);
  ASSERT_FALSE(missing.ok());
  EXPECT_NE(missing.error().message.find("/nonexistent.tif"), std::string::npos);
}

TEST(Terrain, PitHasItsDepthAndExcavationVolumeIsExact) {
  PitOptions p;
  p.length_m = 40;
  p.width_m = 30;
  p.depth_m = 10;
  p.benches = 1;
  p.boulders = 0;
  p.roughness_m = 0.0;
  TerrainGrid g = MakePit(p, 3);
  EXPECT_NEAR(g.Height(0, 0), p.rim_elevation_m - p.depth_m, 0.01);
  EXPECT_NEAR(g.Height(-21, 0), p.rim_elevation_m + 0.02, 0.01);  // on the shore, 1 m out
  // A 2 m deep trench with vertical walls (side slope huge) of width 4 m along 10 m:
  // volume = 2 * 4 * 10 plus two half-disc ends 2 * pi * 2^2 / 2 = 80 + 8 pi.
  TerrainGrid before = g;
  Excavation e;
  e.path_m = {{-5, 0.1}, {5, 0.1}};  // off the grid lines, so no cell sits on the edge
  e.depth_m = 2;
  e.width_m = 4;
  e.side_slope = 1e6;
  const double v = Excavate(g, e);
  EXPECT_NEAR(v, 80 + 8 * M_PI, 0.02 * (80 + 8 * M_PI));  // 0.25 m cells along the edges
  EXPECT_NEAR(before.RemovedVolume(g), v, 1e-6 * v);
  EXPECT_NEAR(before.Height(0, 0.125) - g.Height(0, 0.125), 2.0, 1e-5);
}

TEST(Trajectory, ConstantSpeedOnLinesAndArcs) {
  MotionOptions m;
  m.roll_amp_rad = m.pitch_amp_rad = m.yaw_amp_rad = m.heave_amp_m = 0;
  m.speed_mps = 1.5;
  const Trajectory traj(LawnmowerWaypoints(-20, 20, -10, 10, 5, 1, 5), m, 100.0);
  for (double t = traj.start_time() + m.still_s + m.ramp_s + 1; t < traj.end_time() - 1; t += 3.7) {
    const Kinematics k = traj.At(t);
    EXPECT_NEAR(k.v_map.norm(), 1.5, 1e-6) << t;
    // Body forward is the direction of travel (no crab), body down is map down.
    EXPECT_NEAR((k.q_map_body * Eigen::Vector3d::UnitX()).dot(k.v_map.normalized()), 1.0, 1e-6)
        << t;
    EXPECT_NEAR((k.q_map_body * Eigen::Vector3d::UnitZ()).z(), -1.0, 1e-9);
  }
  Eigen::Vector3d p0;
  Eigen::Quaterniond q0;
  traj.Pose(traj.start_time(), p0, q0);
  EXPECT_NEAR(p0.x(), -25.0, 1e-9);  // the first line starts turn_out before the box
  EXPECT_NEAR(p0.y(), -10.0, 1e-9);
}

}  // namespace
}  // namespace strata::sim
