/// @file tsdf_traverse.h
/// @brief Internal to tsdf_volume.cpp and tsdf_integrate.cpp (and their test): leaf keys (a leaf
/// origin as one sortable integer), a cache of recently seen keys, and the voxel traversal of a ray
/// segment.
#pragma once

#include <openvdb/openvdb.h>

#include <Eigen/Core>
#include <array>
#include <cmath>
#include <cstdint>

namespace strata::mapping::detail {

using Leaf = openvdb::FloatGrid::TreeType::LeafNodeType;
static_assert(Leaf::DIM == 8, "leaf origins are taken with & ~7");

/// Leaf origin as one sortable integer: 21 bits per axis of coord >> 3, offset to be
/// non-negative (covers +-8.4e6 voxels, 840 km at 0.1 m). Ordered by x, then y, then z,
/// like LeafLess in tsdf_volume.cpp.
inline uint64_t LeafKey(const openvdb::Coord& c) {
  constexpr int64_t kBias = int64_t{1} << 20;
  const auto part = [](int v) {
    return static_cast<uint64_t>((int64_t{v} >> 3) + kBias) & 0x1FFFFF;
  };
  return part(c.x()) << 42 | part(c.y()) << 21 | part(c.z());
}

/// Origin (first voxel) of the leaf with leaf-resolution coordinates `leaf`.
inline openvdb::Coord LeafCoordToOrigin(const openvdb::Coord& leaf) {
  constexpr int n = Leaf::DIM;
  return {leaf.x() * n, leaf.y() * n, leaf.z() * n};
}

inline openvdb::Coord LeafOriginOfKey(uint64_t key) {
  constexpr int64_t kBias = int64_t{1} << 20;
  const auto axis = [](uint64_t v) {
    return static_cast<int>((static_cast<int64_t>(v & 0x1FFFFF) - kBias) * 8);
  };
  return {axis(key >> 42), axis(key >> 21), axis(key)};
}

/// A direct-mapped cache of recently seen keys: Insert(key) is false if the key is in it
/// (seen recently: certainly a duplicate), else remembers it and is true. Used to keep
/// most duplicates out of key lists whose users tolerate the rest (a key it forgets is
/// pushed again: touching a leaf twice, or a sort and unique, does no harm).
class RecentKeys {
 public:
  RecentKeys() { slots_.fill(kEmpty); }
  bool Insert(uint64_t key) {
    uint64_t& slot = slots_[(key * 0x9E3779B97F4A7C15ull) >> (64 - kBits)];
    if (slot == key) return false;
    slot = key;
    return true;
  }

 private:
  static constexpr int kBits = 12;
  static constexpr uint64_t kEmpty = ~uint64_t{0};  // never a LeafKey (63 bits used)
  std::array<uint64_t, size_t{1} << kBits> slots_;
};

/// The start of a traversal (below) at s0: the first cell, the step along each axis, the
/// ray parameter of the next cell boundary along each axis and that between two of them.
struct DdaStart {
  openvdb::Coord ijk;
  int step[3];
  double t_max[3], t_delta[3];
  // Four divisions, independent of each other (the set-up's divisions in a chain were
  // most of its time, and it runs two or three times per ray).
  [[gnu::always_inline]] DdaStart(const Eigen::Vector3d& o, const Eigen::Vector3d& u, double s0,
                                  double vs, double shift) {
    const double inv_vs = 1.0 / vs;
    const double q[3] = {(o.x() + s0 * u.x()) * inv_vs + shift,
                         (o.y() + s0 * u.y()) * inv_vs + shift,
                         (o.z() + s0 * u.z()) * inv_vs + shift};
    const double d[3] = {vs / u.x(), vs / u.y(), vs / u.z()};  // +-inf where u is 0
    for (int a = 0; a < 3; ++a) {
      const double f = std::floor(q[a]);
      ijk[a] = static_cast<int>(f);
      const bool pos = u[a] > 0, neg = u[a] < 0;
      step[a] = int(pos) - int(neg);
      // The ray parameter of the first boundary: that above the cell going up, below it
      // going down; none along an axis the ray does not move on.
      t_max[a] = pos | neg ? s0 + (f + double(pos) - q[a]) * d[a] : INFINITY;
      t_delta[a] = pos | neg ? std::abs(d[a]) : INFINITY;
    }
  }
};

/// Amanatides & Woo (1987) traversal of the segment [s0, s1] of the ray o + s u (metres)
/// through cells of size `vs`, cell i spanning [i - shift, i + 1 - shift) in units of vs;
/// calls f(ijk) per cell and stops early if f returns false. Voxels: shift 0.5 (OpenVDB
/// voxel centres at integers). Leaves of 8 voxels: size 8 vs, shift 0.5 / 8.
template <class F>
void Traverse(const Eigen::Vector3d& o, const Eigen::Vector3d& u, double s0, double s1, double vs,
              F&& f, double shift = 0.5) {
  DdaStart d(o, u, s0, vs, shift);
  double t = s0;
  while (t <= s1) {
    if (!f(d.ijk)) return;
    const double* t_max = d.t_max;
    const int a =
        t_max[0] < t_max[1] ? (t_max[0] < t_max[2] ? 0 : 2) : (t_max[1] < t_max[2] ? 1 : 2);
    t = t_max[a];
    d.t_max[a] += d.t_delta[a];
    d.ijk[a] += d.step[a];
  }
}

/// Traverse at voxel resolution (shift 0.5) that also follows the voxel's place in its
/// leaf and a linear function of it: enter(ijk) when the ray enters a leaf (the first
/// included), then f(ijk, offset, v) for each voxel, offset being
/// Leaf::coordToOffset(ijk) and v = c - g . ijk, both kept by stepping rather than
/// recomputed; stops early if f returns false. Visits the cells Traverse visits, in order.
template <class Enter, class F>
void TraverseVoxels(const Eigen::Vector3d& o, const Eigen::Vector3d& u, double s0, double s1,
                    double vs, double c, const Eigen::Vector3d& g, Enter&& enter, F&& f) {
  if (!(s0 <= s1)) return;
  const DdaStart d(o, u, s0, vs, 0.5);
  // The state in scalars, and the axis picked without branches (it is as good as random
  // from step to step): the same choice, and so the same cells, as Traverse's.
  constexpr int kDim = int(Leaf::DIM), kMask = kDim - 1;
  const openvdb::Coord ijk = d.ijk;
  int x = ijk.x(), y = ijk.y(), z = ijk.z();
  double tx = d.t_max[0], ty = d.t_max[1], tz = d.t_max[2];
  const double dx = d.t_delta[0], dy = d.t_delta[1], dz = d.t_delta[2];
  const int sx = d.step[0], sy = d.step[1], sz = d.step[2];
  // A step's change of the offset in the leaf, and the local coordinate a step lands on
  // when it leaves the leaf.
  const int ox = sx * kDim * kDim, oy = sy * kDim, oz = sz;
  const int ex = sx > 0 ? 0 : kMask, ey = sy > 0 ? 0 : kMask, ez = sz > 0 ? 0 : kMask;
  // A step's change of v (exact products: the steps are +-1 or 0).
  const double vx = sx * g.x(), vy = sy * g.y(), vz = sz * g.z();
  double v = c - (x * g.x() + y * g.y() + z * g.z());
  enter(ijk);
  openvdb::Index offset = Leaf::coordToOffset(ijk);
  while (true) {
    if (!f(openvdb::Coord(x, y, z), offset, v)) return;
    const bool c01 = tx < ty, c02 = tx < tz, c12 = ty < tz;
    const bool ax = c01 & c02, ay = !c01 & c12, az = !(ax | ay);
    const double t = ax ? tx : (ay ? ty : tz);
    if (!(t <= s1)) return;
    tx = ax ? tx + dx : tx;
    ty = ay ? ty + dy : ty;
    tz = az ? tz + dz : tz;
    x += ax ? sx : 0;
    y += ay ? sy : 0;
    z += az ? sz : 0;
    v -= ax ? vx : (ay ? vy : vz);
    const bool crossed = ax ? (x & kMask) == ex : (ay ? (y & kMask) == ey : (z & kMask) == ez);
    if (crossed) {
      const openvdb::Coord c(x, y, z);
      enter(c);
      offset = Leaf::coordToOffset(c);
    } else {
      offset += ax ? ox : (ay ? oy : oz);
    }
  }
}

}  // namespace strata::mapping::detail
