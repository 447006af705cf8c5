// One survey of the simulator (internal): the trajectory, the multibeam pings and the
// other sensors' records, written to a vehicle log tick by tick.
#pragma once

#include <cstdint>
#include <functional>
#include <string>

#include "strata/mapping/site_frame.h"
#include "strata/result.h"
#include "strata/sim/config.h"
#include "strata/sim/terrain.h"
#include "strata/sim/truth_io.h"

namespace strata::sim {

/// The simulated site: its frame, terrain, pit and water level.
struct Site {
  mapping::SiteFrame frame{mapping::Geodetic{}};
  TerrainGrid terrain;
  double pit_length_m = 0, pit_width_m = 0, pit_depth_m = 0;
  double water_level_m = 0;
  double not_before_s = 0;  // surveys of a --base site start after its last one
  std::string terrain_source;
  /// The site's name in the log headers: "sim-SCENARIO", or a --base site's own (its
  /// surveys are of the same site, so a store of the base takes them).
  std::string name;
};

/// What one survey produced (its times, size and outage window).
struct SurveyResult {
  double t0 = 0, t1 = 0, path_length_m = 0;
  uint64_t records = 0, pings = 0;
  double outage0 = 0, outage1 = 0;
};

/// Simulates one survey of `site` starting at `t_start` (`survey` numbers its random
/// streams and its log header), writing the log to `log_path` and the truth poses to
/// `tum`; `progress` gets the fraction done, 0 to 1.
Result<SurveyResult> RunSurvey(const SimOptions& c, const Site& site, double t_start,
                               const std::string& log_path, TumWriter& tum, int survey,
                               const std::function<void(double)>& progress);

}  // namespace strata::sim
