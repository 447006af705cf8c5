/// @file ingest_log_parts.h
/// @brief Internal to ingest_log.cpp: the parts of IngestLog that stand alone (where a log
/// stands in the store and the resume checks, the first pass of a smoothed registration).
#pragma once

#include <nlohmann/json.hpp>

#include <cmath>
#include <cstdint>
#include <functional>
#include <string>
#include <vector>

#include "strata/ingest/ingest_log.h"
#include "strata/ingest/map_registration.h"
#include "strata/ingest/pose_trajectory.h"
#include "strata/ingest/scan_loop.h"
#include "strata/mapping/store.h"
#include "strata/mapping/tsdf_volume.h"
#include "strata/result.h"

namespace strata::ingest::detail {

/// Where a log stands in the store, from the versions it already has there. A log whose
/// last version is marked complete is done; one that was interrupted (killed, disk full)
/// resumes after the scan records its committed versions account for, which gives the
/// same versions an uninterrupted run would have (batches restart at every version
/// boundary). By record position, not data time: a ping logged out of order, behind a
/// version boundary's time, belongs to the version it was read in. Versions written
/// before the record range was kept resume after their data time.
struct ResumePoint {
  bool complete = false;
  uint64_t records = 0;          ///< scan records in committed versions (by position)
  double after_s = -INFINITY;    ///< or by data time (versions of older binaries)
  uint64_t committed_scans = 0;  ///< of this log, in its versions
  nlohmann::json registration;   ///< the registration's state after the last version
  bool resuming() const { return records > 0 || std::isfinite(after_s); }
};

/// The ResumePoint of a log from its versions in the store (oldest first).
ResumePoint ResumePointOf(const std::vector<mapping::VersionRecord>& existing);

/// A resume is made with the settings of the interrupted run: others would make the
/// log's later versions another way than its first ones (nothing is written).
Result<void> CheckResumeSettings(const IngestOptions& o,
                                 const std::vector<mapping::VersionRecord>& existing,
                                 const mapping::Store& store, bool poses_from_log);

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
