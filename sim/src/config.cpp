#include "strata/sim/config.h"

namespace strata::sim {

bool ScenarioConfig(const std::string& name, SimOptions& c) {
  c = SimOptions{};
  c.scenario = name;
  if (name == "small" || name == "excavation") {
    // A 40 m x 30 m pit, 10 m deep, one bench; about 2 minutes of lines.
    c.pit_length_m = 40;
    c.pit_width_m = 30;
    c.pit_depth_m = 10;
    c.pit_benches = 1;
    c.line_spacing_m = 6;
    c.cross_lines = 0;
    c.speed_mps = 2.0;
    return true;
  }
  if (name == "bejanca") {
    // The reference survey: 125 m x 90 m, 27 m deep, ~22 minutes, ~1.5 km of lines,
    // 90 s GNSS outage in the middle of the middle line.
    c.pit_length_m = 125;
    c.pit_width_m = 90;
    c.pit_depth_m = 27;
    c.pit_benches = 3;
    c.survey_inset_y_m = 4.5;
    c.line_spacing_m = 9;
    c.cross_lines = 1;
    c.speed_mps = 1.22;
    c.gnss_outage_s = 90;
    return true;
  }
  if (name == "hrov") {
    // A 10-minute underwater mission over the floor of the bejanca pit.
    c.pit_length_m = 125;
    c.pit_width_m = 90;
    c.pit_depth_m = 27;
    c.pit_benches = 3;
    c.vehicle = "hrov";
    c.hrov_depth_m = 15;
    c.survey_inset_x_m = 27.5;  // over the floor: x in [-35, 35], y in [-16, 16]
    c.survey_inset_y_m = 29;
    c.turn_out_m = 4;
    c.line_spacing_m = 5;
    c.cross_lines = 2;
    c.speed_mps = 1.15;
    return true;
  }
  return false;
}

}  // namespace strata::sim
