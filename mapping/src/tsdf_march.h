/// @file tsdf_march.h
/// @brief Internal to tsdf_integrate.cpp: the march's voxel update, over one ray's voxels
/// as TraverseLanes lists them.
#pragma once

#include <algorithm>
#include <cstdint>
#include <vector>

#include "tsdf_leaf_cache.h"
#include "tsdf_traverse_lanes.h"

namespace strata::mapping::detail {

/// What the voxel update reads, copied into each task's frame (not read through a
/// closure), so that the loop keeps its state in registers.
struct MarchConstants {
  double trunc, carve_inside;
  float ftrunc, erosion, keep, w_step, inv_w_step, max_code;
};

struct MarchCounts {
  uint64_t surface = 0, eroded = 0, gone = 0;
};

/// Updates the voxels of lane l of `voxels`, a segment of weight w (`measured`: the ray's
/// own measurement, which erodes surfaces held in front of it; not a beam's sub-ray), in
/// order, through the thread's leaf cache. Appends the leaves it writes to `written` (once
/// per leaf unless the cache forgets it: the caller sorts and makes the list unique) and
/// expands `bbox` by the voxels written. The loop is kept small (it runs per voxel): the
/// leaf's values and masks are used directly, and what is done per leaf (the lookup,
/// recording it as written) is done on entering it.
template <class SdfAccessor, class WeightAccessor>
[[gnu::always_inline]] inline void UpdateLane(const LaneVoxels& voxels, int l, float w,
                                              bool measured, const MarchConstants& c,
                                              LeafCache& cache, SdfAccessor& sdf_acc,
                                              WeightAccessor& w_acc, std::vector<uint64_t>& written,
                                              openvdb::CoordBBox& bbox, MarchCounts& counts) {
  const int n = voxels.count[l];
  const LaneStep* st = voxels.steps.data();
  float* dv = nullptr;
  uint16_t* wv = nullptr;
  uint64_t *sm = nullptr, *wm = nullptr;
  LeafCache::Entry* entry = nullptr;
  bool wrote_leaf = false;
  // A ray's voxels are monotone along each axis, so the bounding box of those it
  // wrote is that of the first and the last.
  int first = -1, last = -1;
  uint64_t surface = 0, eroded = 0, gone = 0;
  const float ew = c.erosion * w;
  // Once per leaf and thread, unless the cache lost it in between (a repeat is
  // harmless: the caller sorts the list and makes it unique).
  const auto record = [&] {
    if (wrote_leaf && !entry->recorded) entry->recorded = true, written.push_back(entry->key);
  };
  for (int k = 0; k < n; ++k) {
    const int32_t packed = st[k].offset[l];
    if (packed < 0) {  // enters a leaf
      if (entry) record();
      const uint64_t key = LeafKey(openvdb::Coord(st[k].x[l], st[k].y[l], st[k].z[l]));
      LeafCache::Entry* e = &cache.At(key);
      if (e->key != key) e = &cache.Fill(key, sdf_acc, w_acc);
      entry = e, dv = e->dv, wv = e->wv, sm = e->sm, wm = e->wm;
      wrote_leaf = false;
    }
    if (!dv) continue;  // carve band over unmapped space
    const unsigned off = static_cast<unsigned>(packed) & (Leaf::SIZE - 1);
    const double sdf = st[k].v[l];
    const unsigned word = off >> 6;
    const uint64_t bit = uint64_t{1} << (off & 63);
    const bool on = (sm[word] & bit) != 0;
    // Most voxels of a band are on, so the select below predicts well as a branch
    // (selecting by arithmetic measured slower).
    const float D = dv[off], W_stored = float(wv[off]) * c.w_step;
    const float W = on ? W_stored : 0.0f;
    if (sdf <= c.trunc) {
      // Held solid, measured well in front of the surface: erode, then average.
      const bool erode = measured & (W > 0) & (D < 0) & (sdf > c.carve_inside);
      const float W_old = erode ? std::max(0.0f, W * c.keep - ew) : W;
      eroded += erode;
      // Weighted running average, weight capped (Curless & Levoy 1996).
      const float d = static_cast<float>(sdf), w_new = W_old + w;
      const float avg = (W_old * D + w * d) / w_new;
      // The code of the new weight: to the nearest step, capped at w_max's code,
      // and at least one (an observed voxel has a weight). The average above used
      // the old code's weight.
      const uint16_t code =
          static_cast<uint16_t>(std::max(1.0f, std::min(w_new * c.inv_w_step + 0.5f, c.max_code)));
      dv[off] = W_old > 0 ? avg : d;
      wv[off] = code;
      sm[word] |= bit, wm[word] |= bit;
      ++surface;
    } else if (on && W > 0 && D <= 0) {
      // Free space through a voxel held solid: erode it.
      const float w_left = W * c.keep - ew;
      // Rounded to the step: one that rounds to nothing is gone.
      const uint16_t code =
          w_left > 0 ? static_cast<uint16_t>(std::min(w_left * c.inv_w_step + 0.5f, c.max_code))
                     : uint16_t{0};
      ++eroded;
      if (code == 0) {
        dv[off] = c.ftrunc, wv[off] = 0;
        sm[word] &= ~bit, wm[word] &= ~bit;
        ++gone;
      } else {
        wv[off] = code;
        wm[word] |= bit;
      }
    } else {
      continue;
    }
    wrote_leaf = true;
    first = first < 0 ? k : first;
    last = k;
  }
  if (entry) record();
  if (first >= 0) {
    const LaneStep &a = st[first], &b = st[last];
    bbox.expand(openvdb::Coord(a.x[l], a.y[l], a.z[l]));
    bbox.expand(openvdb::Coord(b.x[l], b.y[l], b.z[l]));
  }
  counts.surface += surface, counts.eroded += eroded, counts.gone += gone;
}

}  // namespace strata::mapping::detail
