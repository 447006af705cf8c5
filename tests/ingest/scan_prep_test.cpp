// Scan preparation against the simulator's truth: pings + true poses -> points on the
// true terrain.
#include "strata/ingest/scan_prep.h"

#include <gtest/gtest.h>
#include <unistd.h>

#include <filesystem>

#include "strata/ingest/log_reader.h"
#include "strata/sim/simulator.h"
#include "strata/sim/truth_io.h"

namespace strata::ingest {
namespace {

namespace fs = std::filesystem;

struct Residuals {
  double rms = 0, max = 0;
  uint64_t n = 0;
  ScanPrepStats stats;
};

Residuals RunAndCompare(const std::string& name, bool noiseless, bool image, double duration) {
  const fs::path dir =
      fs::temp_directory_path() / ("strata-prep-" + std::to_string(getpid())) / name;
  sim::SimOptions c;
  EXPECT_TRUE(sim::ScenarioConfig("small", c));
  c.noiseless = noiseless;
  c.duration_s = duration;
  c.mbes.acoustic_image = image;
  auto s = sim::Simulate(c, dir.string());
  EXPECT_TRUE(s.ok()) << s.error().message;
  auto traj = PoseTrajectory::ReadTum((dir / "truth/trajectory.tum").string());
  auto terrain = sim::ReadTerrainLocal((dir / "truth/terrain_local.tif").string());
  auto reader = LogReader::Open((dir / "survey.slog").string());
  EXPECT_TRUE(traj.ok() && terrain.ok() && reader.ok());
  ScanPreparer prep((*reader)->header());
  proto::LogRecord r;
  Residuals out;
  double sum2 = 0;
  while (*(*reader)->Next(r)) {
    if (r.has_sound_speed_profile()) {
      EXPECT_TRUE(prep.UseProfile(r.sound_speed_profile()).ok());
    }
    if (!r.has_multibeam()) continue;
    const auto pose = traj->At(r.t());
    if (!pose) {
      prep.CountNoPose(r);
      continue;
    }
    const PreparedScan scan = prep.Prepare(r, *pose);
    for (const auto& p : scan.points_map) {
      const double e = p.z() - terrain->Height(p.x(), p.y());
      sum2 += e * e;
      out.max = std::max(out.max, std::fabs(e));
      ++out.n;
    }
  }
  out.rms = std::sqrt(sum2 / std::max<uint64_t>(1, out.n));
  out.stats = prep.stats();
  fs::remove_all(dir);
  return out;
}

TEST(ScanPrep, NoiselessPingsLandOnTheTrueTerrain) {
  const auto r = RunAndCompare("noiseless", true, false, 30);
  EXPECT_GT(r.n, 50000u);
  // Bilinear terrain vs. ray hit: residuals come from the 0.1 mm bisection, float storage
  // of travel times (~1e-7 relative) and the pose interpolation between 100 Hz samples.
  EXPECT_LT(r.max, 0.01);
  EXPECT_EQ(r.stats.kept + r.stats.no_detection + r.stats.angle_gate + r.stats.range_gate +
                r.stats.quality_gate + r.stats.bad_value,
            r.stats.beams);
}

TEST(ScanPrep, NoisySoundingsHaveThePinnedSpread) {
  const auto r = RunAndCompare("noisy", false, false, 30);
  // sigma = 0.02 m + 0.2 % of range (~12 m here) along the beam, plus 3 % outliers: the
  // vertical RMS is dominated by the outliers (up to 2 m); the median-ish bulk is small.
  EXPECT_GT(r.rms, 0.02);
  EXPECT_LT(r.rms, 1.5);
}

TEST(ScanPrep, StrongestEchoOfAcousticImages) {
  const auto r = RunAndCompare("image", true, true, 5);
  EXPECT_GT(r.n, 10000u);
  EXPECT_LT(r.rms, 0.03);  // 5 cm range bins, parabolic sub-bin interpolation
}

}  // namespace
}  // namespace strata::ingest
