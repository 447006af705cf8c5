/// @file multibeam.h
/// @brief Multibeam pings ray-cast against the true terrain through the true sound speed.
#pragma once

#include <Eigen/Geometry>
#include <random>

#include "strata/ingest/sound_speed.h"
#include "strata/log.pb.h"
#include "strata/sim/config.h"
#include "strata/sim/terrain.h"

namespace strata::sim {

/// Where one acoustic ray meets the terrain.
struct BeamHit {
  bool hit = false;
  double twtt_s = 0;         ///< two-way travel time along the refracted path
  double range_m = 0;        ///< straight-line distance transducer -> hit
  double incidence_rad = 0;  ///< between the arriving ray and the terrain normal
  Eigen::Vector3d p_map = Eigen::Vector3d::Zero();
};

/// Casts a ray from `origin_map` (ENU) leaving along `dir_map` (unit, downward) through
/// `ssp` (depth below `water_level_m`) until it meets `terrain` or passes `max_range_m`.
/// Steps are safe for terrain slopes up to 3.5 (conservative sphere tracing on the
/// height field), then the crossing is bisected to 0.1 mm in depth.
BeamHit CastBeam(const TerrainGrid& terrain, const ingest::SoundSpeedProfile& ssp,
                 double water_level_m, const Eigen::Vector3d& origin_map,
                 const Eigen::Vector3d& dir_map, double max_range_m);

/// Unit beam direction in the sonar frame for across/along angles (proto/strata/log.proto).
Eigen::Vector3d BeamDirection(double across_rad, double along_rad);

/// One ping from the sonar at (origin, q_map_sonar): travel times with range noise,
/// outliers and drop-outs from `noise` (none if `noiseless`), drawn from `rng`. With
/// `noise.acoustic_image` the ping carries beams x bins of intensity instead of detections.
proto::MultibeamPing MakePing(const TerrainGrid& terrain, const ingest::SoundSpeedProfile& ssp,
                              double water_level_m, const Eigen::Vector3d& origin_map,
                              const Eigen::Quaterniond& q_map_sonar, const MultibeamNoise& noise,
                              bool noiseless, uint32_t ping_number, std::mt19937_64& rng);

}  // namespace strata::sim
