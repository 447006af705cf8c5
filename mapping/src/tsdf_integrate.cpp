/// @file tsdf_integrate.cpp
/// @brief TsdfVolume::IntegrateRays: the ray and beam models (strategy in tsdf_volume.h), in
/// stages: make rays, find leaves (with the order by tile beside it: tsdf_batch.cpp), march,
/// collect changes.
#include <tbb/enumerable_thread_specific.h>
#include <tbb/parallel_for.h>
#include <tbb/parallel_sort.h>
#include <tbb/task_group.h>

#include <Eigen/Geometry>
#include <algorithm>
#include <array>
#include <atomic>
#include <cmath>
#include <limits>

#include "strata/mapping/tsdf_volume.h"
#include "tsdf_batch.h"
#include "tsdf_march.h"
#include "tsdf_traverse.h"
#include "tsdf_traverse_lanes.h"

namespace strata::mapping {
namespace {

using detail::AddLeaves;
using detail::Batch;
using detail::FindMissingLeaves;
using detail::KeyLists;
using detail::kNoTile;
using detail::LaneSegment;
using detail::LeafCache;
using detail::LeafCoordToOrigin;
using detail::LeafKey;
using detail::LeafOriginOfKey;
using detail::MarchConstants;
using detail::MarchCounts;
using detail::OrderByTile;
using detail::Ray;
using detail::RecentKeys;
using detail::Tile;
using detail::TileOrder;
using detail::Traverse;
using detail::TraverseLanes;
using detail::UpdateLane;
using Leaf = detail::Leaf;

/// Beam sub-rays go out to this many voxels from the axis (a footprint of 129 x 129 voxels).
constexpr int kMaxSubrayIndex = 64;

/// The segments along a ray: the carve band from s_carve, the truncation band from
/// s_surface to s_end.
struct Segment {
  double s_carve, s_surface, s_end;
};

/// The segments of `ray` (inline, as TileOf and ForEachSubray: they run per ray).
inline Segment SegmentOf(const Batch& b, const Ray& ray) {
  return Segment{std::max(0.0, ray.range - b.trunc - b.band), std::max(0.0, ray.range - b.trunc),
                 ray.range + b.trunc};
}

/// The tile (a column of tile_leaves x tile_leaves leaves) of map coordinate x.
inline int TileOf(const Batch& b, double x) {
  return static_cast<int>(std::floor((x * b.inv_vs + 0.5) * b.inv_tile));
}

/// A segment queued for the march, four of which are traversed together.
struct Pending {
  LaneSegment seg;
  float w;
  bool measured;  // the ray's own measurement (not a beam's sub-ray): erodes
};

/// The march's state per thread (the leaves it wrote and the bounding box of its voxels,
/// which CollectChanges merges; its leaf cache and voxel lists), and the counts.
struct MarchThreads {
  std::atomic<uint64_t> surface_updates{0}, carved{0}, removed{0}, total_rays{0};
  KeyLists touched;
  tbb::enumerable_thread_specific<LeafCache> leaf_cache;
  tbb::enumerable_thread_specific<detail::LaneVoxels> lane_voxels;
  tbb::enumerable_thread_specific<openvdb::CoordBBox> touched_bbox;
};

/// The side of a tile in leaves: wider than the carve and truncation bands and the widest
/// beam footprint of the batch reach.
int TileLeaves(const std::vector<ScanView>& scans, const TsdfOptions& config) {
  const double vs = config.voxel_m, trunc = config.truncation_m, band = config.carve_band_m;
  double max_radius = 0;
  for (const ScanView& scan : scans) {
    if (!scan.points_map || !(scan.beam_width_rad > 0)) continue;
    const double t = std::tan(0.5 * std::clamp(scan.beam_width_rad, 0.0, 0.5));
    for (const auto& pf : *scan.points_map) {
      const double r = (pf.cast<double>() - scan.origin_map).norm();
      if (std::isfinite(r)) max_radius = std::max(max_radius, r * t);
    }
  }
  return static_cast<int>(std::ceil((band + 2 * trunc + max_radius) / (Leaf::DIM * vs))) + 1;
}

/// The first slot of each scan's rays (one per point), and after them the batch's count.
std::vector<size_t> FirstRays(const std::vector<ScanView>& scans) {
  std::vector<size_t> first_ray(scans.size() + 1, 0);
  for (size_t i = 0; i < scans.size(); ++i) {
    first_ray[i + 1] = first_ray[i] + (scans[i].points_map ? scans[i].points_map->size() : 0);
  }
  return first_ray;
}

/// A batch of more rays than 32-bit indices reach (over 200 GB of rays), in two halves.
IntegrationStats IntegrateInHalves(TsdfVolume& volume, const std::vector<ScanView>& scans) {
  IntegrationStats stats;
  const auto mid = scans.begin() + static_cast<std::ptrdiff_t>(scans.size() / 2);
  for (const auto& half :
       {std::vector<ScanView>(scans.begin(), mid), std::vector<ScanView>(mid, scans.end())}) {
    const IntegrationStats s = volume.IntegrateRays(half);
    stats.rays += s.rays, stats.surface_updates += s.surface_updates;
    stats.carved += s.carved, stats.removed += s.removed;
  }
  return stats;
}

/// Beam model: sub-rays on a square lattice of one voxel (vs) spacing across the beam at
/// the range, out to the -3 dB footprint radius r tan(half width), weighted by the
/// Gaussian beam pattern; f(direction, weight) for each (the axis excluded). Used as the
/// rays are made and in the march.
template <class F>
inline void ForEachSubray(const Ray& ray, double vs, F&& f) {
  if (!(ray.half_width > 0)) return;
  const double r = ray.range, hw = ray.half_width;
  const double radius = r * std::tan(hw);
  const int k_max = static_cast<int>(radius / vs);
  if (k_max < 1) return;
  // Lattice axes: the map x axis projected across the beam (so that a downward beam's
  // lattice lines up with the voxel columns), and the axis x it.
  Eigen::Vector3d e1 = Eigen::Vector3d::UnitX() - ray.u.x() * ray.u;
  e1 = e1.norm() > 0.1 ? e1.normalized() : ray.u.unitOrthogonal();
  const Eigen::Vector3d e2 = ray.u.cross(e1);
  const double k = -std::log(2.0) / (hw * hw) / (r * r);
  // The pattern exp(k rho^2) (tan^2(angle) = rho^2 / r^2) is separable over the lattice:
  // exp(k (a vs)^2) exp(k (b vs)^2), a table of 2 k_max + 1 per beam instead of an exp
  // per sub-ray.
  std::array<double, 2 * kMaxSubrayIndex + 1> g;
  const int kk = std::min(k_max, kMaxSubrayIndex);
  for (int a = -kk; a <= kk; ++a) g[a + kk] = std::exp(k * (a * vs) * (a * vs));
  for (int a = -kk; a <= kk; ++a) {
    for (int b = -kk; b <= kk; ++b) {
      const double rho2 = (a * a + b * b) * vs * vs;
      if ((a == 0 && b == 0) || rho2 > radius * radius) continue;
      const Eigen::Vector3d d = (ray.u + (a * vs / r) * e1 + (b * vs / r) * e2).normalized();
      f(d, ray.w * static_cast<float>(g[a + kk] * g[b + kk]));
    }
  }
}

/// Make rays, of scans[range]: each point's slot of b.rays (tx = kNoTile where the point
/// gives no ray), and the keys of the leaves its truncation band (and its sub-rays') need,
/// into `needed`, found by DDA at leaf resolution four segments at a time
/// (TraverseLanesCells). Neighbouring rays (and a beam's sub-rays) share most of their
/// leaves: a key seen recently is not pushed again, which keeps the lists short.
/// @return the number of rays made.
size_t MakeRaysOf(Batch& b, const tbb::blocked_range<size_t>& range, std::vector<uint64_t>& needed,
                  RecentKeys& recent, detail::LaneVoxels& cells) {
  size_t valid = 0;
  std::array<LaneSegment, 4> queue;
  int queued = 0;
  const auto flush = [&] {
    detail::TraverseLanesCells(queue.data(), queued, b.vs * Leaf::DIM, 0.5 / Leaf::DIM, cells);
    for (int l = 0; l < queued; ++l) {
      for (int k = 0; k < cells.count[l]; ++k) {
        const detail::LaneStep& st = cells.steps[size_t(k)];
        const uint64_t key = LeafKey(LeafCoordToOrigin(openvdb::Coord(st.x[l], st.y[l], st.z[l])));
        if (recent.Insert(key)) needed.push_back(key);
      }
    }
    queued = 0;
  };
  const auto add = [&](const Eigen::Vector3d& o, const Eigen::Vector3d& u, double s0, double s1) {
    queue[size_t(queued++)] = {o, u, s0, s1, 0, Eigen::Vector3d::Zero()};
    if (queued == 4) flush();
  };
  for (size_t i = range.begin(); i != range.end(); ++i) {
    const ScanView& scan = b.scans[i];
    if (!scan.points_map) continue;
    const float half_width = static_cast<float>(0.5 * std::clamp(scan.beam_width_rad, 0.0, 0.5));
    // Points (and origins) beyond the leaf keys' range (+-2^20 leaves, 840 km at 0.1 m)
    // are not mapped: their tile and key would wrap.
    const double max_abs = (double(Leaf::DIM) * (1 << 20) - 64) * b.vs;
    const bool origin_ok = scan.origin_map.cwiseAbs().maxCoeff() < max_abs;
    Ray* out = b.rays.get() + b.first_ray[i];
    for (const auto& pf : *scan.points_map) {
      Ray& ray = *out++;
      const Eigen::Vector3d p = pf.cast<double>();
      const double r = (p - scan.origin_map).norm();
      if (!origin_ok || !p.allFinite() || !(r > b.vs) || !(p.cwiseAbs().maxCoeff() < max_abs)) {
        ray.tx = kNoTile;
        continue;
      }
      // One division per ray (there are millions).
      ray = {(p - scan.origin_map) * (1.0 / r),
             r,
             scan.weight,
             half_width,
             TileOf(b, p.x()),
             TileOf(b, p.y()),
             static_cast<uint32_t>(i)};
      ++valid;
      const Segment seg = SegmentOf(b, ray);
      const Eigen::Vector3d& o = scan.origin_map;
      add(o, ray.u, seg.s_surface, seg.s_end);
      ForEachSubray(ray, b.vs,
                    [&](const Eigen::Vector3d& d, float) { add(o, d, seg.s_surface, seg.s_end); });
    }
  }
  if (queued > 0) flush();
  return valid;
}

/// Make rays: all of the batch's, one scan at a time (a ping's few hundred rays, or a
/// beam's sub-rays: work enough), so that a call with a few scans still uses every thread.
void MakeRays(Batch& b) {
  tbb::enumerable_thread_specific<RecentKeys> needed_recent;
  tbb::enumerable_thread_specific<detail::LaneVoxels> needed_cells;
  std::atomic<size_t> valid_rays{0};
  tbb::parallel_for(tbb::blocked_range<size_t>(0, b.scans.size(), 1), [&](const auto& range) {
    auto& needed_out = b.needed.local();
    auto& recent = needed_recent.local();
    auto& cells = needed_cells.local();
    valid_rays += MakeRaysOf(b, range, needed_out, recent, cells);
  });
  b.valid_rays = valid_rays;
}

/// March, one tile (one task): segments are queued four at a time and traversed together
/// (TraverseLanes), then each one's voxels are updated in turn, in queue order
/// (UpdateLane, tsdf_march.h). The constants are copied into the task's frame.
void MarchTile(const Batch& b, const std::vector<uint32_t>& order, const Tile& tile,
               const MarchConstants& constants, openvdb::FloatGrid& sdf, WeightGrid& weight,
               MarchThreads& threads) {
  const MarchConstants c = constants;
  auto sdf_acc = sdf.getAccessor();
  auto w_acc = weight.getAccessor();
  auto& leaves = threads.touched.local();
  auto& cache = threads.leaf_cache.local();
  openvdb::CoordBBox tile_bbox;
  MarchCounts counts;
  uint64_t n_rays = 0;
  std::array<Pending, 4> pending;
  int n_pending = 0;
  auto& voxels = threads.lane_voxels.local();
  const auto flush = [&] {
    std::array<LaneSegment, 4> segs;
    for (int i = 0; i < n_pending; ++i) segs[size_t(i)] = pending[size_t(i)].seg;
    TraverseLanes(segs.data(), n_pending, b.vs, -c.trunc, voxels);
    for (int i = 0; i < n_pending; ++i)
      UpdateLane(voxels, i, pending[size_t(i)].w, pending[size_t(i)].measured, c, cache, sdf_acc,
                 w_acc, leaves, tile_bbox, counts);
    n_pending = 0;
  };
  for (size_t k = tile.begin; k < tile.end; ++k) {
    // The rays of a tile are scattered over the batch: ask for one a few rays ahead.
    if (k + 8 < tile.end) __builtin_prefetch(&b.rays[order[k + 8]]);
    const Ray& ray = b.rays[order[k]];
    const Eigen::Vector3d& o = b.scans[ray.scan].origin_map;
    const Segment seg = SegmentOf(b, ray);
    // The carve band only matters where it crosses mapped leaves: look at leaf
    // resolution first and march voxels only if there are some.
    bool mapped = false;
    if (seg.s_surface > seg.s_carve) {
      Traverse(
          o, ray.u, seg.s_carve, seg.s_surface, b.vs * Leaf::DIM,
          [&](const openvdb::Coord& leaf) {
            mapped = sdf_acc.probeConstLeaf(LeafCoordToOrigin(leaf)) != nullptr;
            return !mapped;
          },
          0.5 / Leaf::DIM);
    }
    const auto march = [&](const Eigen::Vector3d& u, double s0, float w, bool measured) {
      // Signed distance of voxel ijk along u: range - (ijk vs - o) . u.
      pending[n_pending++] = {{o, u, s0, seg.s_end, ray.range + o.dot(u), b.vs * u}, w, measured};
      if (n_pending == 4) flush();
    };
    march(ray.u, mapped ? seg.s_carve : seg.s_surface, ray.w, true);
    ++n_rays;
    ForEachSubray(ray, b.vs, [&](const Eigen::Vector3d& d, float w) {
      march(d, seg.s_surface, w, false);
      ++n_rays;
    });
  }
  if (n_pending > 0) flush();
  threads.touched_bbox.local().expand(tile_bbox);
  threads.surface_updates += counts.surface;
  threads.total_rays += n_rays;
  threads.carved += counts.eroded;
  threads.removed += counts.gone;
}

/// March: the tiles of one colour in parallel (a task each), the colours one after another.
IntegrationStats March(const Batch& b, const TileOrder& tiles, const MarchConstants& constants,
                       openvdb::FloatGrid& sdf, WeightGrid& weight, MarchThreads& threads) {
  for (int color = 0; color < 9; ++color) {
    std::vector<size_t> mine;
    for (size_t t = 0; t < tiles.tiles.size(); ++t) {
      if (tiles.tiles[t].color == color) mine.push_back(t);
    }
    tbb::parallel_for(size_t{0}, mine.size(), [&](size_t m) {
      MarchTile(b, tiles.order, tiles.tiles[mine[m]], constants, sdf, weight, threads);
    });
  }
  IntegrationStats stats;
  stats.rays = threads.total_rays;
  stats.surface_updates = threads.surface_updates;
  stats.carved = threads.carved;
  stats.removed = threads.removed;
  return stats;
}

/// Collect changes: the leaves the march wrote (sorted, unique) and its voxels' bounding box.
ChangeSet CollectChanges(MarchThreads& threads) {
  std::vector<uint64_t> keys;
  for (auto& v : threads.touched) keys.insert(keys.end(), v.begin(), v.end());
  tbb::parallel_sort(keys.begin(), keys.end());
  keys.erase(std::unique(keys.begin(), keys.end()), keys.end());
  ChangeSet cs;
  cs.leaves.reserve(keys.size());
  for (uint64_t key : keys) cs.leaves.push_back(LeafOriginOfKey(key));
  for (const auto& b : threads.touched_bbox) cs.bbox.expand(b);
  return cs;
}

}  // namespace

IntegrationStats TsdfVolume::IntegrateRays(const std::vector<ScanView>& scans) {
  const int tile_leaves = TileLeaves(scans, config_);
  std::vector<size_t> first_ray = FirstRays(scans);
  // Rays are indexed in 32 bits: a batch of more goes in halves.
  if (first_ray.back() > std::numeric_limits<uint32_t>::max() && scans.size() > 1) {
    return IntegrateInHalves(*this, scans);
  }
  Batch batch(scans, config_, tile_leaves, std::move(first_ray));
  MakeRays(batch);
  if (batch.valid_rays == 0) return {};
  // Ordered by tile on one thread while the others find and add the leaves the bands need.
  TileOrder tiles;
  tbb::task_group group;
  group.run([&] { OrderByTile(batch, tiles); });
  AddLeaves(FindMissingLeaves(batch.needed, *sdf_), *sdf_, *weight_);
  group.wait();
  const MarchConstants constants{.trunc = config_.truncation_m,
                                 .carve_inside = config_.carve_inside_m,
                                 .ftrunc = static_cast<float>(config_.truncation_m),
                                 .erosion = config_.carve_erosion,
                                 .keep = config_.carve_keep,
                                 .w_step = weight_step_,
                                 .inv_w_step = inv_weight_step_,
                                 .max_code = max_weight_code_};
  MarchThreads threads;
  const IntegrationStats stats = March(batch, tiles, constants, *sdf_, *weight_, threads);
  pending_.Merge(CollectChanges(threads));
  return stats;
}

}  // namespace strata::mapping
