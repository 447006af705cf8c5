// TSDF integration throughput on the bejanca survey (true poses), side by side:
//   vdbfusion: the loop of PRBonn/vdbfusion's VDBVolume::Integrate (the named peer): a
//              DDA through every voxel of each point's truncation band, one thread, one
//              accessor per grid, weighted average (here with a cap);
//   stepped:   the simpler baseline of earlier sessions: the band sampled in steps of one
//              voxel along the ray (fewer voxels, projective distance);
//   strata:    TsdfVolume::IntegrateRays in batches of kBatch pings, with and without the
//              change-over-time carving band, then the beam model.
// Every integrator runs on memory the process has touched before (WarmUpMemory): on this
// VM the first touch of fresh memory costs about 1.5 s per GB of kernel page clearing,
// and whichever integrator ran first paid it (earlier sessions' baseline did).
// Usage: tsdf_bench [SCENARIO]   (default bejanca; simulated into a temporary directory)
//   TSDF_BENCH_NO_BEAM=1: skip the beam model (the slow one)
//   TSDF_BENCH_REPEAT=N: run the peer and the ray models in turn N times (each run prints
//   its line), then the median ratio and that of the fastest runs
#include <unistd.h>

#include <algorithm>
#include <chrono>
#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <functional>
#include <memory>
#include <vector>

#include <openvdb/math/DDA.h>
#include <openvdb/math/Ray.h>

#include "strata/huge_pages.h"
#include "strata/ingest/scan_loop.h"
#include "strata/mapping/tsdf_volume.h"
#include "strata/sim/simulator.h"

namespace {

using namespace strata;
namespace fs = std::filesystem;

double Seconds(std::chrono::steady_clock::time_point t0) {
  return std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
}

/// Touches `bytes` of heap in leaf-sized blocks and frees them, so that the integrators
/// measured after it all find memory the kernel has handed to the process before.
double WarmUpMemory(size_t bytes) {
  const auto t0 = std::chrono::steady_clock::now();
  std::vector<std::unique_ptr<float[]>> blocks(bytes / 2048);
  for (auto& b : blocks) {
    b.reset(new float[512]);
    std::fill(b.get(), b.get() + 512, 0.5f);
  }
  blocks.clear();
  return Seconds(t0);
}

/// The loop of PRBonn/vdbfusion VDBVolume::Integrate (src/vdbfusion/vdbfusion/
/// VDBVolume.cpp): a ray in index space, openvdb::math::DDA through every voxel of the
/// segment [r - trunc, r + trunc], the signed Euclidean distance from the voxel centre to
/// the point, the weighting function called through a std::function (constant 1), unsafe
/// accessors. One change: the weight is capped at w_max like strata's.
void VdbFusionIntegrate(openvdb::FloatGrid& sdf, openvdb::FloatGrid& weights,
                        const std::vector<ingest::PreparedScan>& scans, float trunc, float w_max) {
  const std::function<float(float)> weighting = [](float) { return 1.0f; };
  const openvdb::math::Transform& xform = sdf.transform();
  const double half = xform.voxelSize()[0] / 2.0;
  auto acc = sdf.getUnsafeAccessor();
  auto wacc = weights.getUnsafeAccessor();
  for (const auto& scan : scans) {
    const Eigen::Vector3d origin = scan.origin_map;
    const openvdb::Vec3R eye(origin.x(), origin.y(), origin.z());
    for (const auto& pf : scan.points_map) {
      const Eigen::Vector3d point = pf.cast<double>();
      const Eigen::Vector3d direction = point - origin;
      openvdb::Vec3R dir(direction.x(), direction.y(), direction.z());
      dir.normalize();
      const auto depth = static_cast<float>(direction.norm());
      const auto ray =
          openvdb::math::Ray<float>(eye, dir, depth - trunc, depth + trunc).worldToIndex(sdf);
      openvdb::math::DDA<decltype(ray)> dda(ray);
      do {
        const auto voxel = dda.voxel();
        const openvdb::Vec3d c = xform.indexToWorld(voxel) + half;
        const Eigen::Vector3d center(c.x(), c.y(), c.z());
        const Eigen::Vector3d v_voxel_origin = center - origin, v_point_voxel = point - center;
        const double proj = v_voxel_origin.dot(v_point_voxel);
        const auto d = static_cast<float>(proj / std::abs(proj) * v_point_voxel.norm());
        if (d > -trunc) {
          const float tsdf = std::min(trunc, d);
          const float weight = weighting(d);
          const float last_weight = wacc.getValue(voxel);
          const float last_tsdf = acc.getValue(voxel);
          const float new_weight = weight + last_weight;
          acc.setValue(voxel, (last_tsdf * last_weight + tsdf * weight) / new_weight);
          wacc.setValue(voxel, std::min(new_weight, w_max));
        }
      } while (dda.step());
    }
  }
}

/// The stepped band march of earlier sessions' baseline.
void BaselineIntegrate(openvdb::FloatGrid& sdf, openvdb::FloatGrid& weights,
                       const std::vector<ingest::PreparedScan>& scans, double vs, double trunc,
                       float w_max) {
  auto acc = sdf.getAccessor();
  auto wacc = weights.getAccessor();
  for (const auto& scan : scans) {
    const Eigen::Vector3d o = scan.origin_map;
    for (const auto& pf : scan.points_map) {
      const Eigen::Vector3d p = pf.cast<double>();
      const double r = (p - o).norm();
      const Eigen::Vector3d u = (p - o) / r;
      // Step through the band at voxel resolution (the original uses a DDA over the
      // segment [p - trunc u, p + trunc u]; fixed steps of one voxel are equivalent here).
      for (double s = r - trunc; s <= r + trunc; s += vs) {
        const Eigen::Vector3d q = o + s * u;
        const openvdb::Coord ijk(static_cast<int>(std::floor(q.x() / vs + 0.5)),
                                 static_cast<int>(std::floor(q.y() / vs + 0.5)),
                                 static_cast<int>(std::floor(q.z() / vs + 0.5)));
        const Eigen::Vector3d c = Eigen::Vector3d(ijk.x(), ijk.y(), ijk.z()) * vs;
        const double d = r - (c - o).dot(u);
        if (d < -trunc) continue;
        const float tsdf = static_cast<float>(std::min(trunc, d));
        const float w = wacc.getValue(ijk);
        const float w_new = w + 1.0f;
        acc.setValue(ijk, (acc.getValue(ijk) * w + tsdf) / w_new);
        wacc.setValue(ijk, std::min(w_new, w_max));
      }
    }
  }
}

}  // namespace

// Pings per integration call: one minute of data (ingest's default batch_pings);
// TSDF_BENCH_BATCH=N overrides it.
const size_t kBatch = [] {
  const char* e = std::getenv("TSDF_BENCH_BATCH");
  char* end = nullptr;
  const unsigned long long n = e ? std::strtoull(e, &end, 10) : 0;
  return e && *e && *end == '\0' && n > 0 && n < 1000000 ? static_cast<size_t>(n) : size_t{600};
}();

int main(int argc, char** argv) {
  strata::ReexecWithHugePageMalloc(argv);
  const std::string scenario = argc > 1 ? argv[1] : "bejanca";
  const fs::path dir =
      fs::temp_directory_path() / ("strata-tsdf-bench-" + std::to_string(getpid()));
  sim::SimOptions c;
  if (!sim::ScenarioConfig(scenario, c)) return 2;
  if (auto s = sim::Simulate(c, dir.string()); !s) {
    std::fprintf(stderr, "%s\n", s.error().message.c_str());
    return 1;
  }
  auto traj = ingest::PoseTrajectory::ReadTum((dir / "truth/trajectory.tum").string());
  auto source = ingest::OpenRecordSource((dir / "survey.slog").string());
  if (!traj || !source) return 1;
  ingest::ScanPreparer prep((*source)->header());
  std::vector<ingest::PreparedScan> scans;
  auto t0 = std::chrono::steady_clock::now();
  const auto loop = ingest::ForEachScan(**source, prep, *traj, {}, [&](const ingest::ScanVisit& v) {
    scans.push_back(prep.Prepare(v.record, v.pose));
    return Result<void>{};
  });
  if (!loop) return 1;
  const double t_prep = Seconds(t0);
  uint64_t points = 0;
  for (const auto& s : scans) points += s.points_map.size();
  std::printf("%s: %zu pings, %llu points; scan preparation (read + ray trace) %.2f s\n",
              scenario.c_str(), scans.size(), static_cast<unsigned long long>(points), t_prep);
  std::printf("memory warm-up: 2 GB first touched in %.2f s\n", WarmUpMemory(size_t{2} << 30));
  std::printf("strata: %zu pings per IntegrateRays call (TSDF_BENCH_BATCH)\n", kBatch);
  std::printf("%-34s %10s %12s %14s %12s\n", "integrator (0.10 m / 0.50 m)", "seconds", "points/s",
              "active voxels", "bytes/voxel");

  openvdb::initialize();
  // One run of a baseline; prints its line and returns its time.
  const auto run_baseline = [&](bool stepped) {
    auto sdf = openvdb::FloatGrid::create(0.5f);
    sdf->setTransform(openvdb::math::Transform::createLinearTransform(0.10));
    auto w = openvdb::FloatGrid::create(0.0f);
    w->setTransform(openvdb::math::Transform::createLinearTransform(0.10));
    const auto start = std::chrono::steady_clock::now();
    if (stepped) {
      BaselineIntegrate(*sdf, *w, scans, 0.10, 0.50, 64.0f);
    } else {
      VdbFusionIntegrate(*sdf, *w, scans, 0.50f, 64.0f);
    }
    const double t = Seconds(start);
    const auto n = sdf->activeVoxelCount();
    std::printf("%-34s %10.2f %12.0f %14llu %12.1f\n",
                stepped ? "stepped band march (1 thread)" : "vdbfusion loop (DDA, 1 thread)", t,
                points / t, static_cast<unsigned long long>(n),
                double(sdf->memUsage() + w->memUsage()) / n);
    return t;
  };
  run_baseline(true);
  // The peer and the ray models take turns, so that both see the same moments of this
  // VM, whose speed drifts by up to 30 % between runs; each ratio is to the peer run just
  // before it, and the summary takes each side's fastest run.
  const char* repeat_env = std::getenv("TSDF_BENCH_REPEAT");
  const int repeat = repeat_env ? std::clamp(std::atoi(repeat_env), 1, 100) : 1;
  double best_peer = INFINITY, best_rays = INFINITY;
  std::vector<double> ratios;
  for (int rep = 0; rep < repeat; ++rep) {
    const double t_peer = run_baseline(false);
    best_peer = std::min(best_peer, t_peer);
    for (double band : {0.0, 3.0}) {
      mapping::TsdfOptions config;
      config.carve_band_m = band;
      mapping::TsdfVolume volume(config);
      t0 = std::chrono::steady_clock::now();
      for (size_t i = 0; i < scans.size(); i += kBatch) {
        std::vector<mapping::ScanView> views;
        for (size_t k = i; k < std::min(scans.size(), i + kBatch); ++k) {
          views.push_back({scans[k].origin_map, &scans[k].points_map, 1.0f});
        }
        volume.IntegrateRays(views);
      }
      const double t = Seconds(t0);
      if (band == 0.0) best_rays = std::min(best_rays, t), ratios.push_back(t_peer / t);
      const auto n = volume.ActiveVoxels();
      char name[64];
      std::snprintf(name, sizeof name, "strata rays, carve band %.1f m", band);
      std::printf("%-34s %10.2f %12.0f %14llu %12.1f  (%.2fx vdbfusion)\n", name, t, points / t,
                  static_cast<unsigned long long>(n), double(volume.MemoryBytes()) / n, t_peer / t);
    }
  }
  std::sort(ratios.begin(), ratios.end());
  std::printf(
      "ray model (no carving) against vdbfusion over %d turns: median %.2fx (%.2f-%.2fx), "
      "fastest runs %.2f s and %.2f s: %.2fx\n",
      repeat, ratios[ratios.size() / 2], ratios.front(), ratios.back(), best_rays, best_peer,
      best_peer / best_rays);
  if (!std::getenv("TSDF_BENCH_NO_BEAM")) {
    // Beam model (cone of the ping's beam width), carve band on.
    mapping::TsdfVolume volume;
    uint64_t rays = 0;
    t0 = std::chrono::steady_clock::now();
    for (size_t i = 0; i < scans.size(); i += kBatch) {
      std::vector<mapping::ScanView> views;
      for (size_t k = i; k < std::min(scans.size(), i + kBatch); ++k) {
        mapping::ScanView v{scans[k].origin_map, &scans[k].points_map, 1.0f};
        v.beam_width_rad = scans[k].beam_width_rad;
        views.push_back(v);
      }
      rays += volume.IntegrateRays(views).rays;
    }
    const double t = Seconds(t0);
    const auto n = volume.ActiveVoxels();
    std::printf("%-34s %10.2f %12.0f %14llu %12.1f  (%.1f sub-rays per beam)\n",
                "strata beam model, carve 3.0 m", t, points / t, static_cast<unsigned long long>(n),
                double(volume.MemoryBytes()) / n, double(rays) / points);
  }
  fs::remove_all(dir);
  return 0;
}
