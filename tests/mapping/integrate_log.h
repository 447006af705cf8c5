/// @file integrate_log.h
/// @brief Test helper: a simulated log's multibeam pings into a TSDF at given poses.
#pragma once

#include <gtest/gtest.h>

#include <filesystem>
#include <vector>

#include "strata/ingest/pose_trajectory.h"
#include "strata/ingest/scan_loop.h"
#include "strata/mapping/tsdf_volume.h"

namespace strata::mapping {

/// Integrates every scan of `log` at its pose in `traj` (ray model), `batch` scans per
/// IntegrateRays call, through the scan loop of strata ingest (scan_loop.h).
inline void IntegrateLog(const std::filesystem::path& log, const ingest::PoseTrajectory& traj,
                         TsdfVolume& volume, size_t batch_pings = 50) {
  auto source = ingest::OpenRecordSource(log.string());
  ASSERT_TRUE(source.ok());
  ingest::ScanPreparer prep((*source)->header());
  std::vector<ingest::PreparedScan> batch;
  auto flush = [&] {
    std::vector<ScanView> views;
    for (const auto& s : batch) views.push_back({s.origin_map, &s.points_map, 1.0f});
    volume.IntegrateRays(views);
    batch.clear();
  };
  const auto loop = ingest::ForEachScan(**source, prep, traj, {}, [&](const ingest::ScanVisit& v) {
    batch.push_back(prep.Prepare(v.record, v.pose));
    if (batch.size() == batch_pings) flush();
    return Result<void>{};
  });
  ASSERT_TRUE(loop.ok()) << loop.error().message;
  flush();
}

}  // namespace strata::mapping
