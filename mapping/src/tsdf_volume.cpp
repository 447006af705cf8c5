#include "strata/mapping/tsdf_volume.h"

#include <tbb/enumerable_thread_specific.h>
#include <tbb/parallel_for.h>
#include <tbb/parallel_sort.h>

#include <algorithm>
#include <atomic>
#include <cmath>
#include <stdexcept>

namespace strata::mapping {
namespace {

using Leaf = openvdb::FloatGrid::TreeType::LeafNodeType;

/// One voxel update produced by a ray.
struct Sample {
  uint64_t leaf_key;  // leaf origin packed for sorting (LeafKey)
  uint64_t order;     // ray << 16 | step: the order updates are applied in
  openvdb::Coord ijk;
  float d;     // signed distance along the ray, metres (surface samples)
  float w;     // weight
  bool carve;  // free-space sample
};

openvdb::Coord LeafOrigin(const openvdb::Coord& c) { return c & ~(Leaf::DIM - 1); }

/// Leaf origin as one sortable integer: 21 bits per axis of coord >> 3, offset to be
/// non-negative (covers +-8.4e6 voxels, 840 km at 0.1 m). Ordered like LeafLess.
uint64_t LeafKey(const openvdb::Coord& c) {
  constexpr int64_t kBias = int64_t{1} << 20;
  const auto part = [](int v) {
    return static_cast<uint64_t>((int64_t{v} >> 3) + kBias) & 0x1FFFFF;
  };
  return part(c.x()) << 42 | part(c.y()) << 21 | part(c.z());
}

bool LeafLess(const openvdb::Coord& a, const openvdb::Coord& b) {
  if (a.x() != b.x()) return a.x() < b.x();
  if (a.y() != b.y()) return a.y() < b.y();
  return a.z() < b.z();
}

/// Amanatides & Woo (1987) voxel traversal of the segment [s0, s1] of the ray o + s u
/// (metres), calling f(ijk) for each voxel; stops early if f returns false.
template <class F>
void Traverse(const Eigen::Vector3d& o, const Eigen::Vector3d& u, double s0, double s1, double vs,
              F&& f) {
  // Shifted index space: voxel i spans [i, i + 1) (OpenVDB voxel centres at integers).
  const Eigen::Vector3d q0 = (o + s0 * u) / vs + Eigen::Vector3d::Constant(0.5);
  openvdb::Coord ijk(static_cast<int>(std::floor(q0.x())), static_cast<int>(std::floor(q0.y())),
                     static_cast<int>(std::floor(q0.z())));
  int step[3];
  double t_max[3], t_delta[3];
  for (int a = 0; a < 3; ++a) {
    if (u[a] > 0) {
      step[a] = 1;
      t_max[a] = s0 + (ijk[a] + 1 - q0[a]) * vs / u[a];
      t_delta[a] = vs / u[a];
    } else if (u[a] < 0) {
      step[a] = -1;
      t_max[a] = s0 + (ijk[a] - q0[a]) * vs / u[a];
      t_delta[a] = -vs / u[a];
    } else {
      step[a] = 0;
      t_max[a] = INFINITY;
      t_delta[a] = INFINITY;
    }
  }
  double t = s0;
  while (t <= s1) {
    if (!f(ijk)) return;
    const int a =
        t_max[0] < t_max[1] ? (t_max[0] < t_max[2] ? 0 : 2) : (t_max[1] < t_max[2] ? 1 : 2);
    t = t_max[a];
    t_max[a] += t_delta[a];
    ijk[a] += step[a];
  }
}

}  // namespace

bool TsdfConfig::IsValid(std::string* why) const {
  auto fail = [&](const char* m) {
    if (why) *why = m;
    return false;
  };
  if (!(voxel_m > 0.001 && voxel_m < 100)) return fail("voxel_m must be in (0.001, 100)");
  if (!(truncation_m >= voxel_m)) return fail("truncation_m must be at least one voxel");
  if (!(w_max > 0)) return fail("w_max must be positive");
  if (!(carve_band_m >= 0)) return fail("carve_band_m must be >= 0");
  if (!(carve_erosion >= 0)) return fail("carve_erosion must be >= 0");
  return true;
}

void ChangeSet::Merge(const ChangeSet& o) {
  std::vector<openvdb::Coord> merged;
  merged.reserve(leaves.size() + o.leaves.size());
  std::merge(leaves.begin(), leaves.end(), o.leaves.begin(), o.leaves.end(),
             std::back_inserter(merged), LeafLess);
  merged.erase(std::unique(merged.begin(), merged.end()), merged.end());
  leaves = std::move(merged);
  bbox.expand(o.bbox);
}

TsdfVolume::TsdfVolume(const TsdfConfig& config) : config_(config) {
  std::string why;
  if (!config.IsValid(&why)) throw std::invalid_argument("TSDF config: " + why);
  openvdb::initialize();
  const auto xform = openvdb::math::Transform::createLinearTransform(config.voxel_m);
  sdf_ = openvdb::FloatGrid::create(static_cast<float>(config.truncation_m));
  sdf_->setTransform(xform);
  sdf_->setName("sdf");
  sdf_->setGridClass(openvdb::GRID_LEVEL_SET);
  weight_ = openvdb::FloatGrid::create(0.0f);
  weight_->setTransform(xform->copy());
  weight_->setName("weight");
}

openvdb::Coord TsdfVolume::VoxelOf(const Eigen::Vector3d& p) const {
  const double vs = config_.voxel_m;
  return {static_cast<int>(std::floor(p.x() / vs + 0.5)),
          static_cast<int>(std::floor(p.y() / vs + 0.5)),
          static_cast<int>(std::floor(p.z() / vs + 0.5))};
}

Eigen::Vector3d TsdfVolume::CenterOf(const openvdb::Coord& c) const {
  return Eigen::Vector3d(c.x(), c.y(), c.z()) * config_.voxel_m;
}

uint64_t TsdfVolume::ActiveVoxels() const { return sdf_->activeVoxelCount(); }
uint64_t TsdfVolume::MemoryBytes() const { return sdf_->memUsage() + weight_->memUsage(); }

ChangeSet TsdfVolume::TakeChanges() {
  ChangeSet out = std::move(pending_);
  pending_ = ChangeSet{};
  return out;
}

IntegrationStats TsdfVolume::IntegrateRays(const std::vector<ScanView>& scans) {
  const double vs = config_.voxel_m, trunc = config_.truncation_m, band = config_.carve_band_m;
  // Rays of the batch, numbered in scan order (the order updates are applied in).
  std::vector<std::pair<uint32_t, uint32_t>> rays;  // (scan, point)
  for (uint32_t s = 0; s < scans.size(); ++s) {
    if (!scans[s].points_map) continue;
    for (uint32_t i = 0; i < scans[s].points_map->size(); ++i) rays.emplace_back(s, i);
  }
  IntegrationStats stats;
  stats.rays = rays.size();
  if (rays.empty()) return stats;

  // 1. Samples, in parallel over blocks of rays. The grids are only read here; a
  // free-space sample is kept only where the map (before this batch) holds a solid voxel.
  tbb::enumerable_thread_specific<std::vector<Sample>> local;
  tbb::enumerable_thread_specific<openvdb::FloatGrid::ConstAccessor> sdf_readers(
      [this] { return static_cast<const openvdb::FloatGrid&>(*sdf_).getConstAccessor(); });
  tbb::parallel_for(tbb::blocked_range<size_t>(0, rays.size(), 1024), [&](const auto& range) {
    auto& out = local.local();
    auto& reader = sdf_readers.local();
    for (size_t r = range.begin(); r != range.end(); ++r) {
      const ScanView& scan = scans[rays[r].first];
      const Eigen::Vector3d o = scan.origin_map;
      const Eigen::Vector3d p = (*scan.points_map)[rays[r].second].cast<double>();
      const double range_m = (p - o).norm();
      if (!(range_m > vs) || !p.allFinite()) continue;
      const Eigen::Vector3d u = (p - o) / range_m;
      uint16_t step = 0;
      Traverse(o, u, std::max(0.0, range_m - trunc - band), range_m + trunc, vs,
               [&](const openvdb::Coord& ijk) {
                 const double sdf = range_m - (CenterOf(ijk) - o).dot(u);  // + in front
                 if (sdf < -trunc) return false;
                 const bool carve = sdf > trunc;
                 float held = 0;
                 if (carve && !(reader.probeValue(ijk, held) && held <= 0)) {
                   ++step;
                   return true;
                 }
                 out.push_back({LeafKey(ijk), uint64_t{r} << 16 | step++, ijk,
                                static_cast<float>(carve ? trunc : sdf), scan.weight, carve});
                 return true;
               });
    }
  });
  std::vector<Sample> samples;
  size_t total = 0;
  for (const auto& v : local) total += v.size();
  samples.reserve(total);
  for (auto& v : local) samples.insert(samples.end(), v.begin(), v.end());
  local.clear();

  // 2. Sort by leaf, then by (ray, step): a total order, so the result is deterministic.
  tbb::parallel_sort(samples.begin(), samples.end(), [](const Sample& a, const Sample& b) {
    return a.leaf_key != b.leaf_key ? a.leaf_key < b.leaf_key : a.order < b.order;
  });

  // 3. Leaf groups; create the leaves that surface samples need (serially: topology).
  struct Group {
    size_t begin, end;
    Leaf *sdf = nullptr, *weight = nullptr;
  };
  std::vector<Group> groups;
  for (size_t i = 0; i < samples.size();) {
    size_t j = i;
    const openvdb::Coord origin = LeafOrigin(samples[i].ijk);
    bool surface = false;
    while (j < samples.size() && samples[j].leaf_key == samples[i].leaf_key)
      surface |= !samples[j++].carve;
    Group g{i, j};
    if (surface) {
      g.sdf = sdf_->tree().touchLeaf(origin);
      g.weight = weight_->tree().touchLeaf(origin);
    } else {
      g.sdf = sdf_->tree().probeLeaf(origin);
      g.weight = weight_->tree().probeLeaf(origin);
    }
    if (g.sdf && g.weight) groups.push_back(g);
    i = j;
  }

  // 4. Update the leaves in parallel, one task per leaf.
  const float w_max = config_.w_max, erosion = config_.carve_erosion;
  const float ftrunc = static_cast<float>(trunc);
  std::vector<uint8_t> changed(groups.size(), 0);
  std::atomic<uint64_t> surface_updates{0}, carved{0}, removed{0};
  tbb::parallel_for(size_t{0}, groups.size(), [&](size_t gi) {
    const Group& g = groups[gi];
    uint64_t n_surface = 0, n_carved = 0, n_removed = 0;
    for (size_t k = g.begin; k < g.end; ++k) {
      const Sample& s = samples[k];
      const openvdb::Index off = Leaf::coordToOffset(s.ijk);
      const bool on = g.sdf->isValueOn(off);
      const float D = g.sdf->getValue(off), W = on ? g.weight->getValue(off) : 0.0f;
      if (!s.carve) {
        // Weighted running average, weight capped (Curless & Levoy 1996, eq. 5-6).
        const float w_new = W + s.w;
        g.sdf->setValueOn(off, W > 0 ? (W * D + s.w * s.d) / w_new : s.d);
        g.weight->setValueOn(off, std::min(w_new, w_max));
        ++n_surface;
      } else if (on && W > 0 && D <= 0) {
        // Free space through a voxel held solid: erode it.
        const float w_left = W - erosion * s.w;
        ++n_carved;
        if (w_left <= 0) {
          g.sdf->setValueOff(off, ftrunc);
          g.weight->setValueOff(off, 0.0f);
          ++n_removed;
        } else {
          g.weight->setValueOn(off, w_left);
        }
      } else {
        continue;
      }
      changed[gi] = 1;
    }
    surface_updates += n_surface;
    carved += n_carved;
    removed += n_removed;
  });
  stats.surface_updates = surface_updates;
  stats.carved = carved;
  stats.removed = removed;

  // 5. Change tracking: the leaves touched and the voxels' bounding box.
  ChangeSet cs;
  for (size_t gi = 0; gi < groups.size(); ++gi) {
    if (!changed[gi]) continue;
    cs.leaves.push_back(LeafOrigin(samples[groups[gi].begin].ijk));
    for (size_t k = groups[gi].begin; k < groups[gi].end; ++k) cs.bbox.expand(samples[k].ijk);
  }
  pending_.Merge(cs);
  return stats;
}

}  // namespace strata::mapping
