// bench/tsdf_ab: runs two builds of the TSDF integrator (A: a revision, B: the working
// tree; see run.sh) on the same synthetic survey, in turn, in one process: the same grid
// (a hash of every batch's stats and change set and of every leaf of both grids), and
// the time each spends in IntegrateRays.
#include <algorithm>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <random>

#include "api.h"

// Synthetic multibeam survey: lines back and forth over a terrain that is dug between
// passes (so the carving erodes and removes), with outliers, beam widths for the beam model.
int main() {
  std::mt19937 rng(3);
  std::normal_distribution<double> noise(0, 0.03);
  std::uniform_real_distribution<double> uni(0, 1);
  auto terrain = [](double x, double y, int pass) {
    double z = -20 + 1.5 * std::sin(x * 0.15) + 1.0 * std::cos(y * 0.2);
    if (pass >= 2 && std::hypot(x - 20, y - 10) < 6) z -= 2.0;  // the dig
    return z;
  };
  std::vector<std::vector<AbScan>> batches;
  for (int pass = 0; pass < 4; ++pass) {
    for (int line = 0; line < 3; ++line) {
      std::vector<AbScan> batch;
      const double y0 = -10 + line * 12;
      for (int ping = 0; ping < 300; ++ping) {
        AbScan s;
        const double x = (pass % 2 ? 60 - ping * 0.2 : ping * 0.2);
        s.origin = Eigen::Vector3d(x, y0 + 0.3 * std::sin(ping * 0.05), -2);
        s.beam = pass == 3 ? 0.02 : 0.0;
        for (int b = 0; b < 101; ++b) {
          const double a = (b - 50) * 0.02;  // +-1 rad across
          const Eigen::Vector3d u(0.02 * std::sin(ping * 0.1), std::sin(a), -std::cos(a));
          // march to the terrain
          double r = 1;
          for (; r < 80; r += 0.05) {
            const Eigen::Vector3d p = s.origin + r * u.normalized();
            if (p.z() < terrain(p.x(), p.y(), pass)) break;
          }
          if (r >= 80) continue;
          r += noise(rng);
          if (uni(rng) < 0.01) r *= 0.6;  // outlier
          s.points.push_back((s.origin + r * u.normalized()).cast<float>());
        }
        if (ping % 97 == 5) s.points.push_back(Eigen::Vector3f(NAN, 0, 0));
        batch.push_back(std::move(s));
      }
      batches.push_back(std::move(batch));
    }
  }
  // AB_TURNS=N: N turns of each side per setting (default 3), A and B alternating.
  const char* turns_env = std::getenv("AB_TURNS");
  const int turns = turns_env ? std::clamp(std::atoi(turns_env), 1, 50) : 3;
  int bad = 0;
  for (double band : {0.0, 3.0}) {
    std::vector<double> ta, tb;
    AbResult a, b;
    for (int t = 0; t < turns; ++t) {
      a = RunA(batches, band), ta.push_back(a.seconds);
      b = RunB(batches, band), tb.push_back(b.seconds);
    }
    std::sort(ta.begin(), ta.end()), std::sort(tb.begin(), tb.end());
    std::printf(
        "carve band %.1f m: %llu rays, %llu updates, %llu eroded, %llu removed\n"
        "  A %016llx %llu voxels, %.3f s median (%.3f-%.3f)\n"
        "  B %016llx %llu voxels, %.3f s median (%.3f-%.3f)  %s, B/A %.3f\n",
        band, (unsigned long long)b.rays, (unsigned long long)b.updates,
        (unsigned long long)b.carved, (unsigned long long)b.removed, (unsigned long long)a.hash,
        (unsigned long long)a.voxels, ta[ta.size() / 2], ta.front(), ta.back(),
        (unsigned long long)b.hash, (unsigned long long)b.voxels, tb[tb.size() / 2], tb.front(),
        tb.back(), a.hash == b.hash ? "the same grid" : "DIFFERENT GRIDS",
        tb[tb.size() / 2] / ta[ta.size() / 2]);
    bad += a.hash != b.hash;
  }
  return bad;
}
