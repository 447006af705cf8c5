/// @file integrate_log.h
/// @brief Test helper: a simulated log's multibeam pings into a TSDF at given poses.
#pragma once

#include <gtest/gtest.h>

#include <filesystem>
#include <vector>

#include "strata/ingest/log_reader.h"
#include "strata/ingest/pose_trajectory.h"
#include "strata/ingest/scan_prep.h"
#include "strata/mapping/tsdf_volume.h"

namespace strata::mapping {

/// Integrates every multibeam ping of `log` at its pose in `traj` (ray model), `batch`
/// pings per IntegrateRays call, using the log's sound speed profiles.
inline void IntegrateLog(const std::filesystem::path& log, const ingest::PoseTrajectory& traj,
                         TsdfVolume& volume, size_t batch_pings = 50) {
  auto reader = ingest::LogReader::Open(log.string());
  ASSERT_TRUE(reader.ok());
  ingest::ScanPreparer prep((*reader)->header());
  std::vector<ingest::PreparedScan> batch;
  auto flush = [&] {
    std::vector<ScanView> views;
    for (const auto& s : batch) views.push_back({s.origin_map, &s.points_map, 1.0f});
    volume.IntegrateRays(views);
    batch.clear();
  };
  proto::LogRecord r;
  while (*(*reader)->Next(r)) {
    if (r.has_sound_speed_profile()) {
      ASSERT_TRUE(prep.UseProfile(r.sound_speed_profile()).ok());
    }
    if (!r.has_multibeam()) continue;
    const auto pose = traj.At(r.t());
    if (!pose) continue;
    batch.push_back(prep.Prepare(r, *pose));
    if (batch.size() == batch_pings) flush();
  }
  flush();
}

}  // namespace strata::mapping
