// The TSDF on simulated surveys with true (and localized) poses: surface accuracy against the true
// terrain, and a dig that shows its full depth after one survey over it.
#include <gtest/gtest.h>
#include <unistd.h>

#include <algorithm>
#include <filesystem>

#include "integrate_log.h"
#include "strata/ingest/localizer.h"
#include "strata/ingest/log_reader.h"
#include "strata/ingest/scan_prep.h"
#include "strata/mapping/heightmap.h"
#include "strata/mapping/tsdf_volume.h"
#include "strata/sim/simulator.h"
#include "strata/sim/truth_io.h"

namespace strata::mapping {
namespace {

namespace fs = std::filesystem;

fs::path Dir(const std::string& name) {
  return fs::temp_directory_path() / ("strata-tsdf-" + std::to_string(getpid())) / name;
}

TEST(TsdfSim, SmallSurveySurfaceMatchesTheTruth) {
  sim::SimOptions c;
  ASSERT_TRUE(sim::ScenarioConfig("small", c));
  ASSERT_TRUE(sim::Simulate(c, Dir("small").string()).ok());
  auto truth = ingest::PoseTrajectory::ReadTum((Dir("small") / "truth/trajectory.tum").string());
  auto terrain = sim::ReadTerrainLocal((Dir("small") / "truth/terrain_local.tif").string());
  ASSERT_TRUE(truth.ok() && terrain.ok());
  // With the true poses, and with the poses strata localize makes of the log.
  auto localized = ingest::LocalizeLog((Dir("small") / "survey.slog").string());
  ASSERT_TRUE(localized.ok()) << localized.error().message;
  for (const auto& [name, traj] :
       {std::pair{"true poses", *truth}, std::pair{"localized", localized->Trajectory()}}) {
    TsdfVolume volume;
    IntegrateLog(Dir("small") / "survey.slog", traj, volume);
    const Heightmap h = ExtractTopSurface(volume, 3.0f);
    std::vector<double> flat_err, all_err;
    for (int j = 0; j < h.ny; ++j) {
      for (int i = 0; i < h.nx; ++i) {
        const float z = h.at(i, j);
        if (std::isnan(z)) continue;
        const double e = z - terrain->Height(h.x(i), h.y(j));
        all_err.push_back(std::fabs(e));
        const auto n = terrain->Normal(h.x(i), h.y(j));
        if (n.z() > std::cos(10 * M_PI / 180) &&
            h.weight[static_cast<size_t>(j) * h.nx + i] >= 10) {
          flat_err.push_back(e);
        }
      }
    }
    ASSERT_GT(flat_err.size(), 3000u) << name;  // flat cells seen 10+ times in one survey
    double s2 = 0;
    for (double e : flat_err) s2 += e * e;
    const double rms = std::sqrt(s2 / flat_err.size());
    std::sort(all_err.begin(), all_err.end());
    const double p95 = all_err[all_err.size() * 95 / 100];
    std::printf("small, %s: %zu cells, flat well-observed RMS %.4f m, all-cells p95 %.4f m\n", name,
                all_err.size(), rms, p95);
    // Half the per-sounding sigma at ~10 m (0.02 m + 0.2 % of range = 0.04 m).
    EXPECT_LT(rms, 0.02) << name;
    // IHO S-44 Exclusive Order at the pit's 12 m: sqrt(0.15^2 + (0.0075 * 12)^2) = 0.175 m.
    EXPECT_LT(p95, 0.175) << name;
  }
  fs::remove_all(Dir("small"));
}

TEST(TsdfSim, DigShowsItsFullDepthAfterOneSurvey) {
  sim::SimOptions c;
  ASSERT_TRUE(sim::ScenarioConfig("excavation", c));
  ASSERT_TRUE(sim::Simulate(c, Dir("dig").string()).ok());
  auto traj = ingest::PoseTrajectory::ReadTum((Dir("dig") / "truth/trajectory.tum").string());
  auto before = sim::ReadTerrainLocal((Dir("dig") / "truth/terrain_local_before.tif").string());
  auto after = sim::ReadTerrainLocal((Dir("dig") / "truth/terrain_local_after.tif").string());
  ASSERT_TRUE(traj.ok() && before.ok() && after.ok());
  TsdfVolume volume;
  IntegrateLog(Dir("dig") / "survey_1.slog", *traj, volume);
  IntegrateLog(Dir("dig") / "survey_2.slog", *traj, volume);
  const Heightmap h = ExtractTopSurface(volume, 3.0f);
  // Cells on the trench floor (2 m cut): the surface must be the new floor.
  int floor_cells = 0, at_new = 0;
  for (int j = 0; j < h.ny; ++j) {
    for (int i = 0; i < h.nx; ++i) {
      const double x = h.x(i), y = h.y(j);
      const double cut = before->Height(x, y) - after->Height(x, y);
      if (cut < 1.99 || std::isnan(h.at(i, j))) continue;
      ++floor_cells;
      if (std::fabs(h.at(i, j) - after->Height(x, y)) < 0.2) ++at_new;
    }
  }
  std::printf("dig: %d trench-floor cells, %d at the new floor\n", floor_cells, at_new);
  ASSERT_GT(floor_cells, 1000);
  EXPECT_GT(at_new, 0.98 * floor_cells);
  fs::remove_all(Dir("dig"));
}

}  // namespace
}  // namespace strata::mapping
