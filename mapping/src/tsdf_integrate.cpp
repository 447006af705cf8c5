/// @file tsdf_integrate.cpp
/// @brief TsdfVolume::IntegrateRays: the ray and beam models (strategy in tsdf_volume.h).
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
#include <memory>
#include <unordered_map>

#include "strata/mapping/tsdf_volume.h"
#include "tsdf_march.h"
#include "tsdf_traverse.h"
#include "tsdf_traverse_lanes.h"

namespace strata::mapping {
namespace {

using detail::LaneSegment;
using detail::LeafCache;
using detail::LeafCoordToOrigin;
using detail::LeafKey;
using detail::LeafOriginOfKey;
using detail::MarchConstants;
using detail::MarchCounts;
using detail::RecentKeys;
using detail::Traverse;
using detail::TraverseLanes;
using detail::UpdateLane;
using detail::WeightLeaf;
using Leaf = detail::Leaf;

/// Beam sub-rays go out to this many voxels from the axis (a footprint of 129 x 129 voxels).
constexpr int kMaxSubrayIndex = 64;

}  // namespace

IntegrationStats TsdfVolume::IntegrateRays(const std::vector<ScanView>& scans) {
  const double vs = config_.voxel_m, trunc = config_.truncation_m, band = config_.carve_band_m;
  IntegrationStats stats;

  // Rays of the batch in scan order, each with its scan (for the origin), direction,
  // range and the tile of its hit; 56 bytes, as the march reads them in tile order.
  // Tiles are columns of kTile x kTile leaves, wider than any ray's band (and beam
  // footprint) reaches, so a ray writes only into its own tile and the 8 around it.
  struct Ray {
    Eigen::Vector3d u;
    double range;
    float w, half_width;  // half_width > 0: beam model
    int tx, ty;
    uint32_t scan;
  };
  // The segments along a ray: the carve band from s_carve, the truncation band from
  // s_surface to s_end.
  struct Segment {
    double s_carve, s_surface, s_end;
  };
  const auto segment = [&](const Ray& ray) {
    return Segment{std::max(0.0, ray.range - trunc - band), std::max(0.0, ray.range - trunc),
                   ray.range + trunc};
  };
  double max_radius = 0;
  for (const ScanView& scan : scans) {
    if (!scan.points_map || !(scan.beam_width_rad > 0)) continue;
    const double t = std::tan(0.5 * std::clamp(scan.beam_width_rad, 0.0, 0.5));
    for (const auto& pf : *scan.points_map) {
      const double r = (pf.cast<double>() - scan.origin_map).norm();
      if (std::isfinite(r)) max_radius = std::max(max_radius, r * t);
    }
  }
  const int tile_leaves =
      static_cast<int>(std::ceil((band + 2 * trunc + max_radius) / (Leaf::DIM * vs))) + 1;
  // Built in parallel, one slot per point; a point that gives no ray (not finite, or
  // closer than a voxel) leaves its slot with tx = kNoTile, skipped below.
  constexpr int kNoTile = std::numeric_limits<int>::min();
  std::vector<size_t> first_ray(scans.size() + 1, 0);
  for (size_t i = 0; i < scans.size(); ++i) {
    first_ray[i + 1] = first_ray[i] + (scans[i].points_map ? scans[i].points_map->size() : 0);
  }
  // Rays are indexed in 32 bits: a batch of more (over 200 GB of rays) goes in halves.
  if (first_ray.back() > std::numeric_limits<uint32_t>::max() && scans.size() > 1) {
    const auto mid = scans.begin() + static_cast<std::ptrdiff_t>(scans.size() / 2);
    for (const auto& half :
         {std::vector<ScanView>(scans.begin(), mid), std::vector<ScanView>(mid, scans.end())}) {
      const IntegrationStats s = IntegrateRays(half);
      stats.rays += s.rays, stats.surface_updates += s.surface_updates;
      stats.carved += s.carved, stats.removed += s.removed;
    }
    return stats;
  }
  // Not zeroed first (a batch's rays are some MB, and every slot is written below).
  const size_t n_rays = first_ray.back();
  const std::unique_ptr<Ray[]> rays(new Ray[n_rays]);
  const double inv_vs = 1.0 / vs, inv_tile = 1.0 / (Leaf::DIM * tile_leaves);
  const auto tile = [=](double x) {
    return static_cast<int>(std::floor((x * inv_vs + 0.5) * inv_tile));
  };
  // Beam model: sub-rays on a square lattice of one voxel spacing across the beam at the
  // range, out to the -3 dB footprint radius r tan(half width), weighted by the Gaussian
  // beam pattern; f(direction, weight) for each (the axis excluded).
  const auto for_each_subray = [vs](const Ray& ray, auto&& f) {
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
  };

  // The leaves the truncation bands need are found as the rays are made (DDA at leaf
  // resolution, four segments at a time: TraverseLanesCells). Neighbouring rays (and a
  // beam's sub-rays) share most of their leaves: a key seen recently is not pushed again,
  // which keeps the lists short.
  tbb::enumerable_thread_specific<std::vector<uint64_t>> needed;
  tbb::enumerable_thread_specific<RecentKeys> needed_recent;
  tbb::enumerable_thread_specific<detail::LaneVoxels> needed_cells;
  std::atomic<size_t> valid_rays{0};
  // One scan at a time (a ping's few hundred rays, or a beam's sub-rays: work enough),
  // so that a call with a few scans still uses every thread.
  tbb::parallel_for(tbb::blocked_range<size_t>(0, scans.size(), 1), [&](const auto& range) {
    size_t valid = 0;
    auto& needed_out = needed.local();
    auto& recent = needed_recent.local();
    auto& cells = needed_cells.local();
    std::array<LaneSegment, 4> queue;
    int queued = 0;
    const auto flush = [&] {
      detail::TraverseLanesCells(queue.data(), queued, vs * Leaf::DIM, 0.5 / Leaf::DIM, cells);
      for (int l = 0; l < queued; ++l) {
        for (int k = 0; k < cells.count[l]; ++k) {
          const detail::LaneStep& st = cells.steps[size_t(k)];
          const uint64_t key =
              LeafKey(LeafCoordToOrigin(openvdb::Coord(st.x[l], st.y[l], st.z[l])));
          if (recent.Insert(key)) needed_out.push_back(key);
        }
      }
      queued = 0;
    };
    const auto add = [&](const Eigen::Vector3d& o, const Eigen::Vector3d& u, double s0, double s1) {
      queue[size_t(queued++)] = {o, u, s0, s1, 0, Eigen::Vector3d::Zero()};
      if (queued == 4) flush();
    };
    for (size_t i = range.begin(); i != range.end(); ++i) {
      const ScanView& scan = scans[i];
      if (!scan.points_map) continue;
      const float half_width = static_cast<float>(0.5 * std::clamp(scan.beam_width_rad, 0.0, 0.5));
      // Points (and origins) beyond the leaf keys' range (+-2^20 leaves, 840 km at 0.1 m)
      // are not mapped: their tile and key would wrap.
      const double max_abs = (double(Leaf::DIM) * (1 << 20) - 64) * vs;
      const bool origin_ok = scan.origin_map.cwiseAbs().maxCoeff() < max_abs;
      Ray* out = rays.get() + first_ray[i];
      for (const auto& pf : *scan.points_map) {
        Ray& ray = *out++;
        const Eigen::Vector3d p = pf.cast<double>();
        const double r = (p - scan.origin_map).norm();
        if (!origin_ok || !p.allFinite() || !(r > vs) || !(p.cwiseAbs().maxCoeff() < max_abs)) {
          ray.tx = kNoTile;
          continue;
        }
        // One division per ray (there are millions).
        ray = {
            (p - scan.origin_map) * (1.0 / r), r, scan.weight, half_width, tile(p.x()), tile(p.y()),
            static_cast<uint32_t>(i)};
        ++valid;
        const Segment seg = segment(ray);
        const Eigen::Vector3d& o = scan.origin_map;
        add(o, ray.u, seg.s_surface, seg.s_end);
        for_each_subray(
            ray, [&](const Eigen::Vector3d& d, float) { add(o, d, seg.s_surface, seg.s_end); });
      }
    }
    if (queued > 0) flush();
    valid_rays += valid;
  });
  if (valid_rays == 0) return stats;
  // 1. Rays by tile (batch order within a tile), tiles by colour (tx mod 3,
  //    ty mod 3). Tiles of one colour are 3 tiles apart, so their rays never write the
  //    same leaf: each colour's tiles run in parallel, the colours one after another.
  //    The order of updates is fixed by the data, so the result does not depend on the
  //    number of threads.
  struct Tile {
    size_t begin, end;
    int color;
  };
  std::vector<uint32_t> order;  // ray indices, by tile
  std::vector<Tile> tiles;
  // A counting sort (stable, so batch order within a tile): the tiles are numbered in the
  // order they first appear, then counted and the rays placed. A batch has some hundreds
  // of tiles and neighbouring rays mostly share one, so the map is rarely asked.
  const auto make_order = [&] {
    std::vector<uint32_t> tile_of(n_rays);
    std::unordered_map<uint64_t, uint32_t> index;
    std::vector<size_t> count;
    uint64_t last_key = 0;
    uint32_t last = 0;
    bool have_last = false;  // every key is possible (tile (-1, -1) is all ones)
    for (size_t i = 0; i < n_rays; ++i) {
      const Ray& ray = rays[i];
      if (ray.tx == kNoTile) continue;
      const uint64_t key =
          uint64_t{static_cast<uint32_t>(ray.tx)} << 32 | static_cast<uint32_t>(ray.ty);
      if (!have_last || key != last_key) {
        last_key = key, have_last = true;
        last = index.try_emplace(key, static_cast<uint32_t>(tiles.size())).first->second;
        if (last == tiles.size()) {
          const int cx = ((ray.tx % 3) + 3) % 3, cy = ((ray.ty % 3) + 3) % 3;
          tiles.push_back({0, 0, cx * 3 + cy});
          count.push_back(0);
        }
      }
      tile_of[i] = last;
      ++count[last];
    }
    size_t begin = 0;
    for (size_t t = 0; t < tiles.size(); ++t) {
      tiles[t].begin = tiles[t].end = begin;
      begin += count[t];
    }
    order.resize(valid_rays);
    for (size_t i = 0; i < n_rays; ++i) {
      if (rays[i].tx != kNoTile) order[tiles[tile_of[i]].end++] = static_cast<uint32_t>(i);
    }
  };
  // Done on one thread while the others look up the leaves the bands need (2).
  tbb::task_group group;
  group.run(make_order);

  // 2. Which of the leaves the bands need are missing is asked in parallel (lookups only:
  //    the tree does not change until all are answered); most exist already. A duplicate
  //    key is only looked up again; the sdf and weight trees always have the same leaves.
  std::vector<uint64_t> missing;
  {
    tbb::enumerable_thread_specific<std::vector<uint64_t>> found;
    std::vector<const std::vector<uint64_t>*> lists;
    for (const auto& keys : needed) lists.push_back(&keys);
    tbb::parallel_for(size_t{0}, lists.size(), [&](size_t l) {
      const auto& keys = *lists[l];
      tbb::parallel_for(tbb::blocked_range<size_t>(0, keys.size(), 4096), [&](const auto& range) {
        auto acc = sdf_->getConstAccessor();
        auto& out = found.local();
        for (size_t i = range.begin(); i != range.end(); ++i) {
          if (!acc.probeConstLeaf(LeafOriginOfKey(keys[i]))) out.push_back(keys[i]);
        }
      });
    });
    for (const auto& v : found) missing.insert(missing.end(), v.begin(), v.end());
  }
  // The missing leaves are built in parallel (allocating and filling them was most of
  // the serial time), each with the value and state of the tile it replaces, as
  // touchLeaf would; only putting them in the trees is serial (below). addLeaf replaces a
  // leaf of the same origin, so the keys are made unique first, and none of them has a
  // leaf in either tree (the weight tree has the sdf tree's leaves).
  tbb::parallel_sort(missing.begin(), missing.end());
  missing.erase(std::unique(missing.begin(), missing.end()), missing.end());
  std::vector<std::unique_ptr<Leaf>> new_leaves(missing.size());
  std::vector<std::unique_ptr<WeightLeaf>> new_wleaves(missing.size());
  tbb::parallel_for(tbb::blocked_range<size_t>(0, missing.size(), 256), [&](const auto& range) {
    auto sdf_acc = sdf_->getConstAccessor();
    auto w_acc = weight_->getConstAccessor();
    for (size_t i = range.begin(); i != range.end(); ++i) {
      const openvdb::Coord origin = LeafOriginOfKey(missing[i]);
      float d = 0;
      const bool d_on = sdf_acc.probeValue(origin, d);
      uint16_t w = 0;
      const bool w_on = w_acc.probeValue(origin, w);
      new_leaves[i] = std::make_unique<Leaf>(origin, d, d_on);
      new_wleaves[i] = std::make_unique<WeightLeaf>(origin, w, w_on);
    }
  });
  const auto make_leaves = [&] {
    auto sdf_acc = sdf_->getAccessor();
    auto w_acc = weight_->getAccessor();
    // Released only once a tree owns it (addLeaf can throw making a branch).
    for (size_t i = 0; i < missing.size(); ++i) {
      sdf_acc.addLeaf(new_leaves[i].get());
      new_leaves[i].release();
      w_acc.addLeaf(new_wleaves[i].get());
      new_wleaves[i].release();
    }
  };

  make_leaves();
  group.wait();

  // 3. The march, one colour after another (UpdateLane, tsdf_march.h).
  const MarchConstants constants{trunc,
                                 config_.carve_inside_m,
                                 static_cast<float>(trunc),
                                 config_.carve_erosion,
                                 config_.carve_keep,
                                 weight_step_,
                                 inv_weight_step_,
                                 max_weight_code_};
  std::atomic<uint64_t> surface_updates{0}, carved{0}, removed{0}, total_rays{0};
  tbb::enumerable_thread_specific<std::vector<uint64_t>> touched;
  tbb::enumerable_thread_specific<LeafCache> leaf_cache;
  tbb::enumerable_thread_specific<detail::LaneVoxels> lane_voxels;
  tbb::enumerable_thread_specific<openvdb::CoordBBox> touched_bbox;
  for (int color = 0; color < 9; ++color) {
    std::vector<size_t> mine;
    for (size_t t = 0; t < tiles.size(); ++t) {
      if (tiles[t].color == color) mine.push_back(t);
    }
    tbb::parallel_for(size_t{0}, mine.size(), [&](size_t m) {
      const Tile& tile = tiles[mine[m]];
      const MarchConstants c = constants;
      auto sdf_acc = sdf_->getAccessor();
      auto w_acc = weight_->getAccessor();
      auto& leaves = touched.local();
      auto& cache = leaf_cache.local();
      openvdb::CoordBBox tile_bbox;
      MarchCounts counts;
      uint64_t n_rays = 0;
      // The march: segments are queued four at a time and traversed together
      // (TraverseLanes), then each one's voxels are updated in turn, in queue order.
      struct Pending {
        LaneSegment seg;
        float w;
        bool measured;  // the ray's own measurement (not a beam's sub-ray): erodes
      };
      std::array<Pending, 4> pending;
      int n_pending = 0;
      auto& voxels = lane_voxels.local();
      const auto flush = [&] {
        std::array<LaneSegment, 4> segs;
        for (int i = 0; i < n_pending; ++i) segs[size_t(i)] = pending[size_t(i)].seg;
        TraverseLanes(segs.data(), n_pending, vs, -c.trunc, voxels);
        for (int i = 0; i < n_pending; ++i)
          UpdateLane(voxels, i, pending[size_t(i)].w, pending[size_t(i)].measured, c, cache,
                     sdf_acc, w_acc, leaves, tile_bbox, counts);
        n_pending = 0;
      };
      for (size_t k = tile.begin; k < tile.end; ++k) {
        // The rays of a tile are scattered over the batch: ask for one a few rays ahead.
        if (k + 8 < tile.end) __builtin_prefetch(&rays[order[k + 8]]);
        const Ray& ray = rays[order[k]];
        const Eigen::Vector3d& o = scans[ray.scan].origin_map;
        const Segment seg = segment(ray);
        // The carve band only matters where it crosses mapped leaves: look at leaf
        // resolution first and march voxels only if there are some.
        bool mapped = false;
        if (seg.s_surface > seg.s_carve) {
          Traverse(
              o, ray.u, seg.s_carve, seg.s_surface, vs * Leaf::DIM,
              [&](const openvdb::Coord& leaf) {
                mapped = sdf_acc.probeConstLeaf(LeafCoordToOrigin(leaf)) != nullptr;
                return !mapped;
              },
              0.5 / Leaf::DIM);
        }
        const auto march = [&](const Eigen::Vector3d& u, double s0, float w, bool measured) {
          // Signed distance of voxel ijk along u: range - (ijk vs - o) . u.
          pending[n_pending++] = {{o, u, s0, seg.s_end, ray.range + o.dot(u), vs * u}, w, measured};
          if (n_pending == 4) flush();
        };
        march(ray.u, mapped ? seg.s_carve : seg.s_surface, ray.w, true);
        ++n_rays;
        for_each_subray(ray, [&](const Eigen::Vector3d& d, float w) {
          march(d, seg.s_surface, w, false);
          ++n_rays;
        });
      }
      if (n_pending > 0) flush();
      touched_bbox.local().expand(tile_bbox);
      surface_updates += counts.surface;
      total_rays += n_rays;
      carved += counts.eroded;
      removed += counts.gone;
    });
  }
  stats.rays = total_rays;
  stats.surface_updates = surface_updates;
  stats.carved = carved;
  stats.removed = removed;

  // 4. Change tracking: the leaves written and the voxels' bounding box.
  std::vector<uint64_t> keys;
  for (auto& v : touched) keys.insert(keys.end(), v.begin(), v.end());
  tbb::parallel_sort(keys.begin(), keys.end());
  keys.erase(std::unique(keys.begin(), keys.end()), keys.end());
  ChangeSet cs;
  cs.leaves.reserve(keys.size());
  for (uint64_t key : keys) cs.leaves.push_back(LeafOriginOfKey(key));
  for (const auto& b : touched_bbox) cs.bbox.expand(b);
  pending_.Merge(cs);
  return stats;
}

}  // namespace strata::mapping
