// The TSDF march's voxel traversal by itself (mapping/src/tsdf_traverse.h, TraverseVoxels),
// on a million random multibeam-like rays (up to 57 deg off vertical, ranges 15-25 m) over
// their truncation band (0.10 m voxels, 0.50 m truncation), with a trivial visitor: the
// cost of a DDA step and of a ray's set-up, without the voxel updates.
// Usage: traverse_bench   (prints three runs)
#include <chrono>
#include <cmath>
#include <cstdio>
#include <random>
#include <vector>

#include "../mapping/src/tsdf_traverse.h"

int main() {
  using strata::mapping::detail::TraverseVoxels;
  std::mt19937 rng(1);
  std::uniform_real_distribution<double> uni(-1, 1);
  struct Ray {
    Eigen::Vector3d o, u;
    double r;
  };
  std::vector<Ray> rays(1000000);
  for (auto& ray : rays) {
    ray.o = Eigen::Vector3d(uni(rng) * 100, uni(rng) * 100, -20 + uni(rng));
    const double across = uni(rng), along = 0.1 * uni(rng);
    ray.u = Eigen::Vector3d(std::sin(across), along, -std::cos(across)).normalized();
    ray.r = 20 + 5 * uni(rng);
  }
  const double vs = 0.1, trunc = 0.5;
  for (int run = 0; run < 3; ++run) {
    long steps = 0, enters = 0;
    double sum = 0;  // keeps the visits from being optimised away
    const auto t0 = std::chrono::steady_clock::now();
    for (const auto& ray : rays) {
      const double c0 = ray.r + ray.o.dot(ray.u);
      TraverseVoxels(
          ray.o, ray.u, ray.r - trunc, ray.r + trunc, vs, c0, vs * ray.u,
          [&](openvdb::Coord c) { ++enters, sum += c.x(); },
          [&](const openvdb::Coord&, openvdb::Index offset, double v) {
            if (v < -trunc) return false;
            ++steps, sum += offset * 1e-9 + v;
            return true;
          });
    }
    const double t = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
    std::printf(
        "%.3f s: %ld steps, %.2f ns per step (set-up included), %.1f leaves entered "
        "per ray (%g)\n",
        t, steps, t / double(steps) * 1e9, double(enters) / double(rays.size()), sum);
  }
  return 0;
}
