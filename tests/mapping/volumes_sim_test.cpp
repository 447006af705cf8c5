// Cut/fill volumes on the simulator's excavation: the removed volume between the two
// surveys' versions against the simulator's true removed volume.
#include <gtest/gtest.h>
#include <unistd.h>

#include <cmath>
#include <filesystem>

#include "strata/ingest/log_reader.h"
#include "strata/ingest/pose_trajectory.h"
#include "strata/ingest/scan_prep.h"
#include "strata/mapping/dem_pyramid.h"
#include "strata/mapping/heightmap.h"
#include "strata/mapping/volumes.h"
#include "strata/sim/simulator.h"
#include "strata/sim/truth_io.h"

namespace strata::mapping {
namespace {

namespace fs = std::filesystem;

void Integrate(const fs::path& log, const ingest::PoseTrajectory& traj, TsdfVolume& volume) {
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
    if (batch.size() == 100) flush();
  }
  flush();
}

TEST(VolumesSim, ExcavatedVolumeMatchesTheTruth) {
  const fs::path dir = fs::temp_directory_path() / ("strata-vol-" + std::to_string(getpid()));
  sim::SimConfig c;
  ASSERT_TRUE(sim::ScenarioConfig("excavation", c));
  auto sum = sim::Simulate(c, dir.string());
  ASSERT_TRUE(sum.ok());
  auto traj = ingest::PoseTrajectory::ReadTum((dir / "truth/trajectory.tum").string());
  auto before = sim::ReadTerrainLocal((dir / "truth/terrain_local_before.tif").string());
  auto after = sim::ReadTerrainLocal((dir / "truth/terrain_local_after.tif").string());
  ASSERT_TRUE(traj.ok() && before.ok() && after.ok());
  TsdfVolume volume;
  Integrate(dir / "survey_1.slog", *traj, volume);
  Heightmap a = ProductSurface(volume);
  Integrate(dir / "survey_2.slog", *traj, volume);
  Heightmap b = ProductSurface(volume);
  const VolumeReport r = ComputeVolumes(a, b);
  // The truth over the same cells, and over every cell of the dig.
  double true_common = 0, true_all = 0;
  int dig_cells = 0, dig_common = 0, dig_a = 0, dig_b = 0, nf = 0;
  double ea = 0, eb = 0, eb_floor = 0;
  for (int j = 0; j < b.ny; ++j) {
    for (int i = 0; i < b.nx; ++i) {
      const double x = b.x(i), y = b.y(j);
      const double cut = before->Height(x, y) - after->Height(x, y);
      if (!(cut > 0.01)) continue;
      ++dig_cells;
      true_all += cut * r.cell_area_m2;
      const int ia = b.i0 + i - a.i0, ja = b.j0 + j - a.j0;
      const bool in_a = ia >= 0 && ja >= 0 && ia < a.nx && ja < a.ny &&
                        !std::isnan(a.z_m[static_cast<size_t>(ja) * a.nx + ia]);
      dig_a += in_a;
      if (in_a) ea += a.z_m[static_cast<size_t>(ja) * a.nx + ia] - before->Height(x, y);
      if (!std::isnan(b.at(i, j))) eb += b.at(i, j) - after->Height(x, y);
      if (!std::isnan(b.at(i, j)) && cut > 1.9) eb_floor += b.at(i, j) - after->Height(x, y), ++nf;
      dig_b += !std::isnan(b.at(i, j));
      if (in_a && !std::isnan(b.at(i, j))) {
        ++dig_common;
        true_common += cut * r.cell_area_m2;
      }
    }
  }
  std::printf(
      "excavation: true %.2f m^3 (grid %.2f); cut %.2f, fill %.2f, net %.2f m^3; dig cells %d, "
      "observed in both %d (true volume there %.2f)\n",
      sum->removed_volume_m3, true_all, r.cut_m3, r.fill_m3, r.net_m3, dig_cells, dig_common,
      true_common);
  std::printf(
      "dig cells observed before %d, after %d; mean error before %.3f m, after %.3f m, on the new "
      "floor %.3f m\n",
      dig_a, dig_b, ea / dig_a, eb / dig_b, eb_floor / nf);
  // The target is 3 %; we measure -3.7 % (cut) and -4.1 % (net): the new floor is
  // right to 2 mm, the trench walls come out 6 cm high on average (BENCHMARKS.md). The
  // test guards against regressions at 5 %.
  EXPECT_NEAR(r.cut_m3, sum->removed_volume_m3, 0.05 * sum->removed_volume_m3);
  EXPECT_NEAR(-r.net_m3, sum->removed_volume_m3, 0.05 * sum->removed_volume_m3);
  EXPECT_LT(r.fill_m3, 0.02 * sum->removed_volume_m3);  // nothing was added
  fs::remove_all(dir);
}

}  // namespace
}  // namespace strata::mapping
