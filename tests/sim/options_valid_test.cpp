// IsValid of the simulator's parameters (MotionOptions, PitOptions, WaterOptions,
// SimOptions): the defaults and every scenario pass, a bad value (a NaN where a double is
// checked) is refused naming its field, and Trajectory refuses bad motion.
#include <gtest/gtest.h>

#include <cmath>
#include <limits>
#include <stdexcept>
#include <string>

#include "../options_check.h"
#include "strata/sim/config.h"
#include "strata/sim/terrain.h"
#include "strata/sim/trajectory.h"

namespace strata::sim {
namespace {

using ::strata::testing::ExpectValid;
using ::strata::testing::kNaN;

TEST(OptionsValid, DefaultsAndScenariosAreValid) {
  ExpectValid(MotionOptions{});
  ExpectValid(PitOptions{});
  ExpectValid(WaterOptions{});
  ExpectValid(SimOptions{});
  for (const char* name : {"small", "bejanca", "hrov", "excavation"}) {
    SimOptions c;
    ASSERT_TRUE(ScenarioConfig(name, c)) << name;
    std::string why;
    EXPECT_TRUE(c.IsValid(&why)) << name << ": " << why;
  }
}

TEST(OptionsValid, MotionOptions) {
  MotionOptions o;
  o.speed_mps = 0;
  EXPECT_REFUSED(o, "speed_mps");
  o = {};
  o.roll_period_s = kNaN;
  EXPECT_REFUSED(o, "roll_period_s");
  o = {};
  o.depth_m = -1;
  EXPECT_REFUSED(o, "depth_m");
  // The trajectory refuses it (it throws on bad waypoints already).
  o = {};
  o.turn_radius_m = kNaN;
  try {
    const Trajectory t({Eigen::Vector2d(0, 0), Eigen::Vector2d(10, 0)}, o, 0);
    ADD_FAILURE() << "a NaN turn radius was taken (duration " << t.end_time() << " s)";
  } catch (const std::invalid_argument& e) {
    EXPECT_NE(std::string(e.what()).find("turn_radius_m"), std::string::npos) << e.what();
  }
}

TEST(OptionsValid, PitOptions) {
  PitOptions o;
  o.depth_m = 0;  // each bench face would be 0 m high
  EXPECT_REFUSED(o, "depth_m");
  o = {};
  o.cell_m = kNaN;
  EXPECT_REFUSED(o, "cell_m");
  o.cell_m = 1e-4;  // a grid of 1e13 cells
  EXPECT_REFUSED(o, "cell_m");
  o = {};
  o.max_elevation_m = o.rim_elevation_m - 1;
  EXPECT_REFUSED(o, "max_elevation_m");
  o = {};
  o.benches = -1;
  EXPECT_REFUSED(o, "benches");
}

TEST(OptionsValid, WaterOptions) {
  WaterOptions o;
  o.density_kgpm3 = kNaN;
  EXPECT_REFUSED(o, "density_kgpm3");
  o = {};
  o.ssp_knee_m = 0;  // the profile's depths must increase
  EXPECT_REFUSED(o, "ssp_knee_m");
  o = {};
  o.ssp_surface_mps = 340;
  EXPECT_REFUSED(o, "ssp_surface_mps");
  o = {};
  o.gravity_mps2 = -9.8;
  EXPECT_REFUSED(o, "gravity_mps2");
}

TEST(OptionsValid, SimOptions) {
  SimOptions o;
  o.duration_s = -1;  // strata simulate --duration: >= 0
  EXPECT_REFUSED(o, "duration_s");
  o.duration_s = kNaN;
  EXPECT_REFUSED(o, "duration_s");
  o = {};
  o.vehicle = "auv";
  EXPECT_REFUSED(o, "vehicle");
  o = {};
  o.gnss_outage_s = -1;  // strata simulate --gnss-outage: >= 0
  EXPECT_REFUSED(o, "gnss_outage_s");
  o = {};
  o.line_spacing_m = 0;
  EXPECT_REFUSED(o, "line_spacing_m");
  o = {};
  o.survey_inset_y_m = o.pit_width_m / 2;  // no survey box left
  EXPECT_REFUSED(o, "survey_inset_y_m");
  o = {};
  o.mbes.rate_hz = 0;
  EXPECT_REFUSED(o, "mbes.rate_hz");
  o = {};
  o.water.ssp_deep_mps = kNaN;
  EXPECT_REFUSED(o, "water: ssp_deep_mps");
}

}  // namespace
}  // namespace strata::sim
