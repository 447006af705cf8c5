// The TSDF march's voxel traversal by itself, on a million random multibeam-like rays (up to
// 57 deg off vertical, ranges 15-25 m) over their truncation band (0.10 m voxels, 0.50 m
// truncation), with a trivial visitor: the cost of a DDA step and of a ray's set-up,
// without the voxel updates. Side by side in turns:
//   one ray:     TraverseVoxels (mapping/src/tsdf_traverse.h), a ray at a time;
//   lanes avx2:  TraverseLanes (tsdf_traverse_lanes.h), four rays at a time, then each
//                ray's voxels visited in turn (leaf entries and offsets found there);
//   lanes scalar: the fallback without AVX2 (TraverseVoxels per segment, into the same
//                lists).
// Usage: traverse_bench   (prints three turns)
#include <chrono>
#include <cmath>
#include <cstdio>
#include <random>
#include <vector>

#include "../mapping/src/tsdf_traverse.h"
#include "../mapping/src/tsdf_traverse_lanes.h"

int main() {
  using namespace strata::mapping::detail;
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
  const auto report = [&](const char* name, double t, long steps, long enters, double sum) {
    std::printf(
        "%-13s %.3f s: %ld steps, %.2f ns per step (set-up included), %.2f leaves "
        "entered per ray (%.6g)\n",
        name, t, steps, t / double(steps) * 1e9, double(enters) / double(rays.size()), sum);
  };
  for (int run = 0; run < 3; ++run) {
    {
      long steps = 0, enters = 0;
      double sum = 0;  // keeps the visits from being optimised away (no chain of
      long isum = 0;   // floating-point adds: that would be the loop's latency)
      const auto t0 = std::chrono::steady_clock::now();
      for (const auto& ray : rays) {
        const double c0 = ray.r + ray.o.dot(ray.u);
        TraverseVoxels(
            ray.o, ray.u, ray.r - trunc, ray.r + trunc, vs, c0, vs * ray.u,
            [&](openvdb::Coord c) { ++enters, sum += c.x(); },
            [&](const openvdb::Coord&, openvdb::Index offset, double v) {
              if (v < -trunc) return false;
              ++steps, isum += offset + (v < 0);
              return true;
            });
      }
      report("one ray",
             std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count(), steps,
             enters, sum + double(isum));
    }
    for (const bool simd : {true, false}) {
      if (simd && !lanes::HaveAvx2()) continue;
      long steps = 0, enters = 0;
      double sum = 0;
      long isum = 0;
      LaneVoxels out;
      const auto t0 = std::chrono::steady_clock::now();
      for (size_t i = 0; i < rays.size(); i += 4) {
        LaneSegment seg[4];
        const int n = int(std::min<size_t>(4, rays.size() - i));
        for (int l = 0; l < n; ++l) {
          const Ray& ray = rays[i + size_t(l)];
          seg[l] = {ray.o,     ray.u, ray.r - trunc, ray.r + trunc, ray.r + ray.o.dot(ray.u),
                    vs * ray.u};
        }
        TraverseLanes(seg, n, vs, -trunc, out, simd);
        for (int l = 0; l < n; ++l) {
          int32_t px = 0, py = 0, pz = 0;
          for (int k = 0; k < out.count[l]; ++k) {
            const LaneStep& s = out.steps[size_t(k)];
            const int32_t x = s.x[l], y = s.y[l], z = s.z[l];
            if (k == 0 || ((x ^ px) | (y ^ py) | (z ^ pz)) & ~7) ++enters, sum += x;
            px = x, py = y, pz = z;
            const auto offset = Leaf::coordToOffset(openvdb::Coord(x, y, z));
            ++steps, isum += offset + (s.v[l] < 0);
          }
        }
      }
      report(simd ? "lanes avx2" : "lanes scalar",
             std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count(), steps,
             enters, sum + double(isum));
    }
  }
  return 0;
}
