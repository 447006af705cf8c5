/// @file tsdf_traverse_lanes.h
/// @brief Internal to tsdf_integrate.cpp (and its test and bench): the voxel traversal of up
/// to four ray segments at once, into a list of the voxels of each.
///
/// One ray's traversal is a chain: every step's axis depends on the step before, with a
/// mispredicted exit per ray. Four rays stepped together in the lanes of AVX2 registers
/// share those cycles (bench/traverse_bench: 5.3 against 8.1 ns a voxel, set-up and leaf
/// tracking included); the voxels are written out per step and lane, each with its offset
/// in its leaf and a mark where it enters one, and the caller then visits each ray's
/// voxels in turn, in the same order as TraverseVoxels (so the updates, and the grid, are
/// the same). The caller's update loop is then smaller than one with the DDA inside it.
#pragma once

#include <immintrin.h>

#include <cstdint>
#include <limits>
#include <vector>

#include "tsdf_traverse.h"

namespace strata::mapping::detail {

/// The segment [s0, s1] of the ray o + s u, and the linear function v = c - g . ijk
/// followed along it (as in TraverseVoxels); a lane stops before the first voxel with
/// v < v_min.
struct LaneSegment {
  Eigen::Vector3d o, u;
  double s0, s1, c;
  Eigen::Vector3d g;
};

/// One step of the four lanes: each lane's voxel, its v, and its offset in its leaf
/// (Leaf::coordToOffset) with the sign bit set where the lane enters a leaf (its first
/// voxel included).
struct alignas(32) LaneStep {
  double v[4];
  int32_t x[4], y[4], z[4], offset[4];
  static constexpr int32_t kEnter = std::numeric_limits<int32_t>::min();
};

/// The voxels of up to four segments: lane l's are steps[0 .. count[l]) at index l.
struct LaneVoxels {
  std::vector<LaneStep> steps;
  int count[4] = {0, 0, 0, 0};
};

namespace lanes {

/// One segment at a time, for machines without AVX2 (and the reference for the lanes):
/// TraverseVoxels into lane l.
inline void StepScalar(const LaneSegment& seg, int l, double vs, double v_min, LaneVoxels& out) {
  int n = 0;
  bool entered = false;
  TraverseVoxels(
      seg.o, seg.u, seg.s0, seg.s1, vs, seg.c, seg.g,
      [&](const openvdb::Coord&) { entered = true; },
      [&](const openvdb::Coord& ijk, openvdb::Index offset, double v) {
        if (v < v_min) return false;
        if (size_t(n) == out.steps.size()) out.steps.resize(out.steps.size() * 2 + 64);
        LaneStep& o = out.steps[size_t(n++)];
        o.v[l] = v, o.x[l] = ijk.x(), o.y[l] = ijk.y(), o.z[l] = ijk.z();
        o.offset[l] = static_cast<int32_t>(offset) | (entered ? LaneStep::kEnter : 0);
        entered = false;
        return true;
      });
  out.count[l] = n;
}

/// TraverseVoxels in the lanes of AVX2 registers: the same operations in the same order
/// (no fused multiply-adds), so the same voxels and values. With another `shift`, the cells
/// of Traverse(..., shift) (the offsets and entries are then of no use).
[[gnu::target("avx2")]] inline void StepAvx2(const LaneSegment* seg, int n_seg, double vs,
                                             double v_min, LaneVoxels& out, double shift = 0.5) {
  // An idle lane: no voxel, and finite values (it is stepped with the others).
  static const LaneSegment kIdle{Eigen::Vector3d::Zero(), Eigen::Vector3d::UnitX(), 0, -1, 0,
                                 Eigen::Vector3d::Zero()};
  const LaneSegment* g[4];
  for (int l = 0; l < 4; ++l) g[l] = l < n_seg ? &seg[l] : &kIdle;
    // STRATA_LANES: a field of the four segments (a macro: a lambda would not be compiled
    // for AVX2).
#define STRATA_LANES(field) _mm256_set_pd(g[3]->field, g[2]->field, g[1]->field, g[0]->field)
  const __m256d zero = _mm256_setzero_pd(), one = _mm256_set1_pd(1.0),
                inf = _mm256_set1_pd(INFINITY), vsv = _mm256_set1_pd(vs),
                inv_vs = _mm256_set1_pd(1.0 / vs), shift_v = _mm256_set1_pd(shift);
  const __m256d s0 = STRATA_LANES(s0);
  const __m256d s1 = STRATA_LANES(s1);
  __m256d on = _mm256_cmp_pd(s0, s1, _CMP_LE_OQ);  // off for empty and idle lanes
  // DdaStart per axis: the cell, the step, the first boundary and that between two.
  __m256d cell[3], step[3], t_max[3], t_delta[3];
  for (int a = 0; a < 3; ++a) {
    const __m256d o = STRATA_LANES(o[a]);
    const __m256d u = STRATA_LANES(u[a]);
    const __m256d q =
        _mm256_add_pd(_mm256_mul_pd(_mm256_add_pd(o, _mm256_mul_pd(s0, u)), inv_vs), shift_v);
    const __m256d d = _mm256_div_pd(vsv, u);
    const __m256d f = _mm256_floor_pd(q);
    const __m256d pos = _mm256_cmp_pd(u, zero, _CMP_GT_OQ),
                  neg = _mm256_cmp_pd(u, zero, _CMP_LT_OQ);
    const __m256d moving = _mm256_or_pd(pos, neg);
    cell[a] = f;
    step[a] = _mm256_sub_pd(_mm256_and_pd(pos, one), _mm256_and_pd(neg, one));
    const __m256d first = _mm256_add_pd(
        s0, _mm256_mul_pd(_mm256_sub_pd(_mm256_add_pd(f, _mm256_and_pd(pos, one)), q), d));
    t_max[a] = _mm256_blendv_pd(inf, first, moving);
    t_delta[a] = _mm256_blendv_pd(inf, _mm256_andnot_pd(_mm256_set1_pd(-0.0), d), moving);
  }
  __m256d x = cell[0], y = cell[1], z = cell[2], tx = t_max[0], ty = t_max[1], tz = t_max[2];
  const __m256d dx = t_delta[0], dy = t_delta[1], dz = t_delta[2], sx = step[0], sy = step[1],
                sz = step[2];
  const __m256d gx = STRATA_LANES(g.x());
  const __m256d gy = STRATA_LANES(g.y());
  const __m256d gz = STRATA_LANES(g.z());
  const __m256d c = STRATA_LANES(c);
#undef STRATA_LANES
  // Exact products (the steps are +-1 or 0), as TraverseVoxels.
  const __m256d vx = _mm256_mul_pd(sx, gx), vy = _mm256_mul_pd(sy, gy), vz = _mm256_mul_pd(sz, gz);
  __m256d v =
      _mm256_sub_pd(c, _mm256_add_pd(_mm256_add_pd(_mm256_mul_pd(x, gx), _mm256_mul_pd(y, gy)),
                                     _mm256_mul_pd(z, gz)));
  const __m256d vmin = _mm256_set1_pd(v_min);
  on = _mm256_and_pd(on, _mm256_cmp_pd(v, vmin, _CMP_NLT_UQ));
  __m256d count = _mm256_setzero_pd();
  const __m128i seven = _mm_set1_epi32(7), enter_bit = _mm_set1_epi32(LaneStep::kEnter);
  // The previous voxel: the first one enters its leaf.
  __m128i px = _mm_xor_si128(_mm256_cvtpd_epi32(x), _mm_set1_epi32(8)), py = _mm_setzero_si128(),
          pz = _mm_setzero_si128();
  size_t n = 0;
  while (_mm256_movemask_pd(on) != 0) {
    if (n == out.steps.size()) out.steps.resize(out.steps.size() * 2 + 64);
    LaneStep& o = out.steps[n++];
    _mm256_store_pd(o.v, v);
    const __m128i xi = _mm256_cvtpd_epi32(x), yi = _mm256_cvtpd_epi32(y),
                  zi = _mm256_cvtpd_epi32(z);
    _mm_store_si128(reinterpret_cast<__m128i*>(o.x), xi);
    _mm_store_si128(reinterpret_cast<__m128i*>(o.y), yi);
    _mm_store_si128(reinterpret_cast<__m128i*>(o.z), zi);
    const __m128i moved = _mm_or_si128(_mm_or_si128(_mm_xor_si128(xi, px), _mm_xor_si128(yi, py)),
                                       _mm_xor_si128(zi, pz));
    const __m128i same = _mm_cmpeq_epi32(_mm_andnot_si128(seven, moved), _mm_setzero_si128());
    px = xi, py = yi, pz = zi;
    const __m128i offset = _mm_or_si128(_mm_or_si128(_mm_slli_epi32(_mm_and_si128(xi, seven), 6),
                                                     _mm_slli_epi32(_mm_and_si128(yi, seven), 3)),
                                        _mm_and_si128(zi, seven));
    _mm_store_si128(reinterpret_cast<__m128i*>(o.offset),
                    _mm_or_si128(offset, _mm_andnot_si128(same, enter_bit)));
    count = _mm256_add_pd(count, _mm256_and_pd(on, one));
    const __m256d c01 = _mm256_cmp_pd(tx, ty, _CMP_LT_OQ), c02 = _mm256_cmp_pd(tx, tz, _CMP_LT_OQ),
                  c12 = _mm256_cmp_pd(ty, tz, _CMP_LT_OQ);
    const __m256d ax = _mm256_and_pd(c01, c02), ay = _mm256_andnot_pd(c01, c12);
    const __m256d t = _mm256_blendv_pd(_mm256_blendv_pd(tz, ty, ay), tx, ax);
    const __m256d dv = _mm256_blendv_pd(_mm256_blendv_pd(vz, vy, ay), vx, ax);
    const __m256d az =
        _mm256_andnot_pd(_mm256_or_pd(ax, ay), _mm256_castsi256_pd(_mm256_set1_epi64x(-1)));
    tx = _mm256_blendv_pd(tx, _mm256_add_pd(tx, dx), ax);
    ty = _mm256_blendv_pd(ty, _mm256_add_pd(ty, dy), ay);
    tz = _mm256_blendv_pd(tz, _mm256_add_pd(tz, dz), az);
    x = _mm256_blendv_pd(x, _mm256_add_pd(x, sx), ax);
    y = _mm256_blendv_pd(y, _mm256_add_pd(y, sy), ay);
    z = _mm256_blendv_pd(z, _mm256_add_pd(z, sz), az);
    v = _mm256_sub_pd(v, dv);
    on = _mm256_and_pd(
        on, _mm256_and_pd(_mm256_cmp_pd(t, s1, _CMP_LE_OQ), _mm256_cmp_pd(v, vmin, _CMP_NLT_UQ)));
  }
  alignas(32) double counts[4];
  _mm256_store_pd(counts, count);
  for (int l = 0; l < 4; ++l) out.count[l] = int(counts[l]);
}

inline bool HaveAvx2() {
  static const bool have = __builtin_cpu_supports("avx2");
  return have;
}

}  // namespace lanes

/// The voxels of segments seg[0 .. n) (n <= 4), as TraverseVoxels visits them at voxel
/// size vs, each up to its end or before its first voxel with v < v_min, into out.
inline void TraverseLanes(const LaneSegment* seg, int n, double vs, double v_min, LaneVoxels& out,
                          bool simd = lanes::HaveAvx2()) {
  if (simd) {
    lanes::StepAvx2(seg, n, vs, v_min, out);
  } else {
    for (int l = 0; l < 4; ++l) {
      out.count[l] = 0;
      if (l < n) lanes::StepScalar(seg[l], l, vs, v_min, out);
    }
  }
}

/// The cells of size `cell` (cell i spanning [i - shift, i + 1 - shift)) that segments
/// seg[0 .. n) cross, as Traverse visits them, into out (the steps' x, y, z; their v and
/// offsets are of no use); the segments' c and g are not used.
inline void TraverseLanesCells(const LaneSegment* seg, int n, double cell, double shift,
                               LaneVoxels& out, bool simd = lanes::HaveAvx2()) {
  if (simd) {
    lanes::StepAvx2(seg, n, cell, -INFINITY, out, shift);
    return;
  }
  for (int l = 0; l < 4; ++l) {
    int count = 0;
    if (l < n) {
      Traverse(
          seg[l].o, seg[l].u, seg[l].s0, seg[l].s1, cell,
          [&](const openvdb::Coord& c) {
            if (size_t(count) == out.steps.size()) out.steps.resize(out.steps.size() * 2 + 64);
            LaneStep& o = out.steps[size_t(count++)];
            o.x[l] = c.x(), o.y[l] = c.y(), o.z[l] = c.z();
            return true;
          },
          shift);
    }
    out.count[l] = count;
  }
}

}  // namespace strata::mapping::detail
