/// @file ingest_log_parts.h
/// @brief Internal to ingest_log.cpp: the parts of IngestLog that stand alone (the resume
/// checks, the first pass of a smoothed registration).
#pragma once

#include <nlohmann/json.hpp>

#include <cstdint>
#include <functional>
#include <string>

#include "strata/ingest/ingest_log.h"
#include "strata/ingest/map_registration.h"
#include "strata/ingest/pose_trajectory.h"
#include "strata/ingest/scan_loop.h"
#include "strata/mapping/tsdf_volume.h"
#include "strata/result.h"

namespace strata::ingest::detail {

/// The settings in which two versions' parameters (ParametersJson) differ, as "name:
/// before -> now" (at most four), leaving out what is meant to change from version to
/// version (the record range, completion, the registration's running state).
std::string SettingsDiff(const nlohmann::json& before, const nlohmann::json& now);

/// A resumed ingest's --registered-poses file cut back to the poses of the committed
/// versions (`lines`, one per scan): the interrupted run may have written poses of scans
/// that the resume integrates, and writes, again. The file is flushed before each commit,
/// so it holds at least those lines unless it is another file.
Result<void> KeepFirstLines(const std::string& path, uint64_t lines);

/// The first pass of a smoothed --register (IngestOptions::register_causal): the log's
/// scans, selected as the ingest pass selects them, aligned window by window by
/// `registrar` to `map` and integrated into it (ray model) after; then the windows'
/// corrections smoothed. `map` is the store's map before this log (a scratch copy);
/// `known`, the scans it holds already (left out, as the ingest pass leaves them out).
Result<CorrectionTrack> RegisterLog(const IngestOptions& o, const proto::LogHeader& header,
                                    const PoseTrajectory& trajectory, mapping::TsdfVolume& map,
                                    MapRegistrar& registrar, const ScanKeySet* known,
                                    const std::function<void(double)>& progress);

}  // namespace strata::ingest::detail
