// The description of a simulated site in truth/site.json (internal to sim/).
#pragma once

#include <nlohmann/json.hpp>
#include <string>

#include "strata/mapping/site_frame.h"
#include "strata/sim/config.h"
#include "strata/sim/terrain.h"

namespace strata::sim {

struct PitSize {
  double length_m = 0, width_m = 0, depth_m = 0;
};

/// Origin, datum, CRS, frames, pit and terrain grid, true and believed extrinsics,
/// every noise parameter, water and sound speed, the USBL transceiver.
nlohmann::json SiteJson(const SimOptions& c, const mapping::SiteFrame& frame, double water_level_m,
                        const PitSize& pit, const TerrainGrid& terrain,
                        const std::string& terrain_source);

}  // namespace strata::sim
