// The TSDF against analytic surfaces: plane, step, weight cap, carving, determinism.
#include "strata/mapping/tsdf_volume.h"

#include <gtest/gtest.h>
#include <tbb/task_arena.h>

#include <cmath>
#include <cstdio>
#include <random>
#include <set>

#include "../../mapping/src/tsdf_traverse.h"
#include "../../mapping/src/tsdf_traverse_lanes.h"
#include "strata/mapping/heightmap.h"

namespace strata::mapping {
namespace {

/// A downward fan of rays from `origin` onto the horizontal plane z = `floor_z`
/// (optionally a step: z = step_z where x > 0), points on a square of half size `half`.
std::vector<Eigen::Vector3f> Floor(const Eigen::Vector3d& origin, double floor_z, double half,
                                   double spacing, double step_z = NAN) {
  std::vector<Eigen::Vector3f> pts;
  for (double x = -half; x <= half + 1e-9; x += spacing) {
    for (double y = -half; y <= half + 1e-9; y += spacing) {
      const double z = (!std::isnan(step_z) && x > 0) ? step_z : floor_z;
      pts.emplace_back(origin.x() + x, origin.y() + y, z);
    }
  }
  return pts;
}

TEST(Tsdf, PlaneSeenHeadOnGivesTheExactSignedDistance) {
  TsdfVolume v;
  // One ray straight down through the column of voxel (0, 0): distance along the ray is
  // the distance to the plane z = 0.03.
  const std::vector<Eigen::Vector3f> pts = {Eigen::Vector3f(0.0f, 0.0f, 0.03f)};
  const Eigen::Vector3d o0(0.0, 0.0, 10.0);
  v.IntegrateRays({{o0, &pts, 1.0f}});
  auto acc = v.sdf()->getConstAccessor();
  for (int k = -4; k <= 5; ++k) {            // |k * 0.1 - 0.03| <= truncation 0.5
    const double expected = k * 0.1 - 0.03;  // + above the plane (towards the sensor)
    float d = 0;
    ASSERT_TRUE(acc.probeValue(openvdb::Coord(0, 0, k), d)) << k;
    EXPECT_NEAR(d, expected, 1e-5) << k;
  }
  float d = 0;
  EXPECT_FALSE(acc.probeValue(openvdb::Coord(0, 0, -5), d));  // behind the band
}

TEST(Tsdf, BeamOfWidthWOnAPlaneUpdatesItsFootprint) {
  // One beam straight down from 20 m onto z = 0, 3 deg wide: its -3 dB footprint has
  // radius 20 tan(1.5 deg) = 0.524 m, about 86 voxel columns of 0.1 m.
  const std::vector<Eigen::Vector3f> pts = {Eigen::Vector3f(0.02f, 0.03f, 0.0f)};
  const Eigen::Vector3d o(0.02, 0.03, 20.0);
  const double width = 3 * M_PI / 180, radius = 20 * std::tan(width / 2);
  auto columns = [&](double beam_width_rad, double* max_r, float* edge_w) {
    TsdfVolume v;
    ScanView s{o, &pts, 1.0f};
    s.beam_width_rad = beam_width_rad;
    v.IntegrateRays({s});
    std::set<std::pair<int, int>> cols;
    *max_r = 0;
    *edge_w = 1;
    for (auto it = v.weight()->cbeginValueOn(); it; ++it) {
      const openvdb::Coord c = it.getCoord();
      if (c.z() != 0) continue;  // the voxel layer at the surface
      cols.insert({c.x(), c.y()});
      const double r = std::hypot(c.x() * 0.1 - 0.02, c.y() * 0.1 - 0.03);
      const float w = v.WeightOf(*it);
      if (r > *max_r) *max_r = r, *edge_w = w;
      // Nearer the axis, more weight: the beam pattern.
      EXPECT_LE(w, 1.0f + 1e-6f);
      EXPECT_GE(w, 0.45f);
    }
    return cols.size();
  };
  double max_r = 0;
  float edge_w = 0;
  EXPECT_EQ(columns(0.0, &max_r, &edge_w), 1u);  // the ray model: one column
  const size_t n = columns(width, &max_r, &edge_w);
  const double expected = M_PI * radius * radius / (0.1 * 0.1);
  EXPECT_NEAR(double(n), expected, 0.15 * expected) << n << " columns";
  EXPECT_NEAR(max_r, radius, 0.1);
  EXPECT_NEAR(edge_w, 0.5f, 0.1f);
}

TEST(Tsdf, StepSurfaceIsExtractedAtBothLevels) {
  TsdfVolume v;
  const Eigen::Vector3d o(0, 0, 5);
  const auto pts = Floor(o, -2.0, 3.0, 0.05, -1.0);
  for (int pass = 0; pass < 3; ++pass) v.IntegrateRays({{o, &pts, 1.0f}});
  const Heightmap h = ExtractTopSurface(v, 2.0f);
  int checked = 0;
  for (int j = 0; j < h.ny; ++j) {
    for (int i = 0; i < h.nx; ++i) {
      const double x = h.x(i), y = h.y(j);
      if (std::fabs(x) > 2.5 || std::fabs(y) > 2.5 || std::fabs(x) < 0.3) continue;
      ASSERT_FALSE(std::isnan(h.at(i, j))) << x << " " << y;
      // The along-ray distance of oblique rays differs from the true distance by a
      // fraction of a voxel near the surface.
      EXPECT_NEAR(h.at(i, j), x > 0 ? -1.0 : -2.0, 0.03) << x << " " << y;
      ++checked;
    }
  }
  EXPECT_GT(checked, 1500);
}

// A cap that is a multiple of its step (10) is reached exactly; one that is not
// (0.7 / 2^-16 = 45875.2) is rounded up to the step, so that a saturated voxel passes a
// threshold of w_max.
TEST(Tsdf, WeightsCapAtWMax) {
  for (const auto& [w_max, w_ray] : {std::pair{10.0f, 1.0f}, std::pair{0.7f, 0.37f}}) {
    TsdfOptions c;
    c.w_max = w_max;
    TsdfVolume v(c);
    const Eigen::Vector3d o(0, 0, 3);
    const auto pts = Floor(o, 0.0, 0.5, 0.1);
    for (int pass = 0; pass < 25; ++pass) v.IntegrateRays({{o, &pts, w_ray}});
    uint32_t top = 0;
    for (auto it = v.weight()->cbeginValueOn(); it; ++it) top = std::max<uint32_t>(top, *it);
    EXPECT_EQ(top, v.WeightCodeAtLeast(w_max)) << w_max;
    EXPECT_GE(v.WeightOf(static_cast<uint16_t>(top)), w_max);
    EXPECT_LT(v.WeightOf(static_cast<uint16_t>(top)), w_max + v.weight_step());
  }
}

// Weights are 16-bit codes times a power-of-two step that holds w_max; a leaf read out
// and written back (the store's round trip) is the same bits.
TEST(Tsdf, WeightCodesHoldWMaxAndRoundTripThroughLeaves) {
  for (float w_max : {0.3f, 1.0f, 10.0f, 64.0f, 1000.0f}) {
    TsdfOptions c;
    c.w_max = w_max;
    TsdfVolume v(c);
    int e = 0;
    EXPECT_EQ(std::frexp(v.weight_step(), &e), 0.5f) << w_max;  // a power of two
    EXPECT_LE(w_max / v.weight_step(), 65535.0f) << w_max;
    EXPECT_GT(2 * w_max / v.weight_step(), 65535.0f) << w_max;  // the smallest such
    EXPECT_NEAR(v.WeightOf(v.WeightCode(w_max)), w_max, v.weight_step() / 2) << w_max;
    EXPECT_EQ(v.WeightCode(-1.0f), 0);
    EXPECT_EQ(v.WeightCode(std::nanf("")), 0);
    EXPECT_EQ(v.WeightCode(1e9f), 65535);
    // A threshold on weights is the same threshold on codes.
    for (float t : {0.0f, v.weight_step() * 0.5f, 0.25f * w_max, w_max, 2 * w_max}) {
      const uint32_t k = v.WeightCodeAtLeast(t);
      if (k > 0) {
        EXPECT_LT(v.WeightOf(static_cast<uint16_t>(k - 1)), t) << w_max << " " << t;
      }
      if (k <= 65535) {
        EXPECT_GE(v.WeightOf(static_cast<uint16_t>(k)), t) << w_max << " " << t;
      }
    }
  }
  // Weights that are not multiples of the step, averaged and carved (a second pass over
  // a floor dug 0.3 m deeper), then read out and written back as the store does.
  TsdfVolume a;
  const Eigen::Vector3d o(0.3, -0.2, 6);
  const auto pts = Floor(o, 0.0, 1.0, 0.1);
  const auto dug = Floor(o, -0.3, 1.0, 0.1);
  a.IntegrateRays({{o, &pts, 0.37f}});
  a.IntegrateRays({{o, &pts, 0.37f}});
  const IntegrationStats st = a.IntegrateRays({{o, &dug, 0.61f}});
  EXPECT_GT(st.carved, 0u);
  TsdfVolume b;
  uint64_t active[8];
  float sdf[512], weight[512];
  for (const auto& origin : a.AllLeaves()) {
    ASSERT_TRUE(a.GetLeaf(origin, active, sdf, weight));
    b.SetLeaf(origin, active, sdf, weight);
  }
  ASSERT_GT(a.ActiveVoxels(), 1000u);
  ASSERT_EQ(a.ActiveVoxels(), b.ActiveVoxels());
  auto wb = b.weight()->getConstAccessor();
  auto sb = b.sdf()->getConstAccessor();
  for (auto it = a.weight()->cbeginValueOn(); it; ++it) {
    ASSERT_EQ(*it, wb.getValue(it.getCoord()));
    ASSERT_GT(*it, 0);
  }
  for (auto it = a.sdf()->cbeginValueOn(); it; ++it) ASSERT_EQ(*it, sb.getValue(it.getCoord()));
}

TEST(Tsdf, FreeSpaceErodesADugFloorInOnePass) {
  TsdfVolume v;
  const Eigen::Vector3d o(0, 0, 10);
  const auto before = Floor(o, 0.0, 4.0, 0.1);
  const auto after = Floor(o, -2.0, 4.0, 0.1);  // 2 m dug away
  for (int pass = 0; pass < 3; ++pass) v.IntegrateRays({{o, &before, 1.0f}});
  // The same coverage after the dig as before it ("one survey pass over it").
  IntegrationStats s;
  for (int pass = 0; pass < 3; ++pass) {
    const IntegrationStats p = v.IntegrateRays({{o, &after, 1.0f}});
    s.carved += p.carved;
    s.removed += p.removed;
  }
  EXPECT_GT(s.carved, 0u);
  EXPECT_GT(s.removed, 0u);
  const Heightmap h1 = ExtractTopSurface(v, 1.0f);
  int deeper = 0, total = 0;
  for (int j = 0; j < h1.ny; ++j) {
    for (int i = 0; i < h1.nx; ++i) {
      if (std::fabs(h1.x(i)) > 3 || std::fabs(h1.y(j)) > 3) continue;
      ++total;
      if (!std::isnan(h1.at(i, j)) && std::fabs(h1.at(i, j) + 2.0) < 0.05) ++deeper;
    }
  }
  EXPECT_EQ(deeper, total);
}

TEST(Tsdf, SameResultForAnyThreadCountAndChangesAreTracked) {
  const Eigen::Vector3d o(0.3, -0.2, 8);
  const auto pts = Floor(o, -1.0, 5.0, 0.07, -0.4);
  auto run = [&](int threads) {
    TsdfVolume v;
    tbb::task_arena arena(threads);
    arena.execute([&] {
      for (int pass = 0; pass < 2; ++pass)
        v.IntegrateRays({{o, &pts, 1.0f}, {o + Eigen::Vector3d(1, 0, 0), &pts, 0.5f}});
    });
    return v;
  };
  TsdfVolume a = run(1), b = run(2);
  ASSERT_EQ(a.ActiveVoxels(), b.ActiveVoxels());
  auto acc_b = b.sdf()->getConstAccessor();
  auto wb = b.weight()->getConstAccessor();
  auto wa = a.weight()->getConstAccessor();
  for (auto it = a.sdf()->cbeginValueOn(); it; ++it) {
    ASSERT_EQ(*it, acc_b.getValue(it.getCoord()));
    ASSERT_EQ(wa.getValue(it.getCoord()), wb.getValue(it.getCoord()));
  }
  // Every active voxel is inside a reported leaf and inside the reported bbox.
  const ChangeSet cs = a.TakeChanges();
  EXPECT_FALSE(cs.empty());
  for (auto it = a.sdf()->cbeginValueOn(); it; ++it) {
    const openvdb::Coord c = it.getCoord();
    EXPECT_TRUE(cs.bbox.isInside(c));
    EXPECT_TRUE(std::binary_search(cs.leaves.begin(), cs.leaves.end(), c & ~7,
                                   [](const openvdb::Coord& x, const openvdb::Coord& y) {
                                     return x.x() != y.x()   ? x.x() < y.x()
                                            : x.y() != y.y() ? x.y() < y.y()
                                                             : x.z() < y.z();
                                   }));
  }
  EXPECT_TRUE(a.TakeChanges().empty());
}

/// The march's traversal of four segments at once against the plain DDA, with AVX2 and
/// without: the same voxels in the same order for each segment, each with its offset in its
/// leaf and the value of a linear function, the entry into a leaf marked exactly where the
/// leaf changes (the first voxel included), the segment's end and the stop before the first
/// value under v_min honoured; the two kinds give identical output. Random rays,
/// axis-parallel ones, rays through voxel corners (ties between axes), empty-length
/// segments, negative coordinates, and groups of one to four segments. The same at leaf
/// resolution (TraverseLanesCells).
TEST(Tsdf, LaneTraversalVisitsTheVoxelsOfTheDda) {
  using detail::Leaf;
  struct Case {
    Eigen::Vector3d o, u;
    double s0, s1;
  };
  std::vector<Case> cases;
  // Voxel boundaries are at (i + 0.5) vs: these rays start on a corner and cross corners.
  const double vs = 0.1;
  const Eigen::Vector3d corner(0.05, -0.35, 0.75);
  for (const Eigen::Vector3d& u :
       {Eigen::Vector3d(1, 1, 1), Eigen::Vector3d(-1, -1, -1), Eigen::Vector3d(1, 1, 0),
        Eigen::Vector3d(1, -1, 0), Eigen::Vector3d(0, 0, -1)}) {
    cases.push_back({corner, u.normalized(), 0.0, 3.0});
    cases.push_back({corner, u.normalized(), 1.0, 1.0});  // one point: one voxel
  }
  std::mt19937 rng(7);
  std::uniform_real_distribution<double> pos(-20.0, 20.0), dir(-1.0, 1.0), len(0.0, 6.0);
  for (int trial = 0; trial < 2000; ++trial) {
    const Eigen::Vector3d o(pos(rng), pos(rng), pos(rng));
    Eigen::Vector3d u(dir(rng), dir(rng), dir(rng));
    if (trial % 10 == 0) u[trial % 3] = 0;  // parallel to a voxel face
    if (trial % 50 == 0) u = Eigen::Vector3d::Unit(trial % 3) * (trial % 100 ? 1 : -1);
    if (!(u.norm() > 1e-6)) continue;
    const double s0 = len(rng);
    cases.push_back({o, u.normalized(), s0, trial % 13 == 0 ? s0 : s0 + len(rng)});
  }
  detail::LaneVoxels simd_out, scalar_out;
  const bool have_simd = detail::lanes::HaveAvx2();
  for (size_t first = 0, group = 0; first < cases.size(); ++group) {
    const int n = static_cast<int>(std::min<size_t>(1 + group % 4, cases.size() - first));
    detail::LaneSegment seg[4];
    std::vector<openvdb::Coord> cells[4];
    std::vector<double> values[4];
    for (int l = 0; l < n; ++l) {
      const Case& r = cases[first + size_t(l)];
      detail::Traverse(r.o, r.u, r.s0, r.s1, vs, [&](const openvdb::Coord& c) {
        cells[l].push_back(c);
        return true;
      });
      seg[l] = {r.o, r.u, r.s0, r.s1, pos(rng) * 100, vs * r.u};
      for (const auto& c : cells[l]) {
        values[l].push_back(seg[l].c -
                            (c.x() * seg[l].g.x() + c.y() * seg[l].g.y() + c.z() * seg[l].g.z()));
      }
    }
    // v_min: none, or half way between two voxels' values (v falls along a segment).
    // The values are those of one lane (the others stop wherever that falls for them).
    double v_min = -INFINITY;
    const std::vector<double>& cut = values[group % size_t(n)];
    if (group % 3 == 1 && cut.size() > 2) {
      const size_t m = cut.size() / 2;
      v_min = 0.5 * (cut[m] + cut[m - 1]);
    }
    detail::TraverseLanes(seg, n, vs, v_min, scalar_out, false);
    if (have_simd) detail::TraverseLanes(seg, n, vs, v_min, simd_out, true);
    for (int l = 0; l < n; ++l) {
      const size_t k = first + size_t(l);
      ASSERT_FALSE(cells[l].empty()) << "case " << k;
      size_t expected_n = 0;
      while (expected_n < cells[l].size() && !(values[l][expected_n] < v_min)) ++expected_n;
      ASSERT_EQ(scalar_out.count[l], static_cast<int>(expected_n)) << "case " << k;
      for (size_t i = 0; i < expected_n; ++i) {
        const detail::LaneStep& st = scalar_out.steps[i];
        const openvdb::Coord got(st.x[l], st.y[l], st.z[l]);
        ASSERT_EQ(got, cells[l][i]) << "case " << k << " voxel " << i;
        const bool enter = i == 0 || (cells[l][i] & ~7) != (cells[l][i - 1] & ~7);
        EXPECT_EQ(st.offset[l] < 0, enter) << "case " << k << " voxel " << i;
        EXPECT_EQ(static_cast<openvdb::Index>(st.offset[l] & 511), Leaf::coordToOffset(got))
            << "case " << k << " voxel " << i;
        EXPECT_NEAR(st.v[l], values[l][i], 1e-9) << "case " << k << " voxel " << i;
      }
      if (!have_simd) continue;
      ASSERT_EQ(simd_out.count[l], scalar_out.count[l]) << "case " << k;
      for (int i = 0; i < scalar_out.count[l]; ++i) {
        const detail::LaneStep &a = simd_out.steps[size_t(i)], &b = scalar_out.steps[size_t(i)];
        EXPECT_TRUE(a.x[l] == b.x[l] && a.y[l] == b.y[l] && a.z[l] == b.z[l] &&
                    a.offset[l] == b.offset[l] && a.v[l] == b.v[l])
            << "case " << k << " voxel " << i;
      }
    }
    // At leaf resolution (the cells the march's leaves are found by).
    for (const bool simd : {false, true}) {
      if (simd && !have_simd) continue;
      detail::TraverseLanesCells(seg, n, vs * Leaf::DIM, 0.5 / Leaf::DIM, scalar_out, simd);
      for (int l = 0; l < n; ++l) {
        std::vector<openvdb::Coord> leaves, got;
        detail::Traverse(
            seg[l].o, seg[l].u, seg[l].s0, seg[l].s1, vs * Leaf::DIM,
            [&](const openvdb::Coord& c) {
              leaves.push_back(c);
              return true;
            },
            0.5 / Leaf::DIM);
        for (int i = 0; i < scalar_out.count[l]; ++i) {
          const detail::LaneStep& st = scalar_out.steps[size_t(i)];
          got.emplace_back(st.x[l], st.y[l], st.z[l]);
        }
        EXPECT_EQ(got, leaves) << "case " << first + size_t(l) << (simd ? " (AVX2)" : "");
      }
    }
    first += size_t(n);
  }
  if (!have_simd) std::printf("[   NOTE   ] no AVX2 here: the scalar lanes alone were checked\n");
}
}  // namespace
}  // namespace strata::mapping
