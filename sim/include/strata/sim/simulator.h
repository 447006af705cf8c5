/// @file simulator.h
/// @brief `strata simulate`: a site, a vehicle, its sensors, and the truth.
///
/// Writes DIR/survey.slog (or survey_1.slog and survey_2.slog for `excavation`),
/// DIR/truth/trajectory.tum, DIR/truth/terrain.tif (terrain_before/after.tif for
/// excavation), DIR/truth/terrain_local*.tif (the local grid, for --base) and
/// DIR/truth/site.json. Deterministic for a seed.
#pragma once

#include <functional>
#include <string>
#include <vector>

#include "strata/result.h"
#include "strata/sim/config.h"

namespace strata::sim {

/// What one run produced.
struct SimSummary {
  std::vector<std::string> logs;  ///< paths written
  uint64_t records = 0;
  uint64_t pings = 0;
  double path_length_m = 0;
  double duration_s = 0;         ///< data time of all surveys
  double removed_volume_m3 = 0;  ///< excavation only
};

/// Runs `config` into `out_dir` (created). `base_dir`: an earlier run whose site (origin,
/// terrain as changed by its digs) is reused. `progress` gets a fraction in [0, 1].
/// Errors: kIo (files), kInvalidArgument (bad terrain, base or parameters).
Result<SimSummary> Simulate(const SimOptions& config, const std::string& out_dir,
                            const std::string& base_dir = "",
                            const std::function<void(double)>& progress = nullptr);

}  // namespace strata::sim
