/// @file tsdf_volume.h
/// @brief Sparse truncated signed distance field on OpenVDB, with change over time.
///
/// Two grids of the same topology: signed distance D (metres, positive in front of the
/// surface, i.e. towards the sensor, clamped to +-truncation, float) and weight W (16-bit
/// fixed point, see WeightGrid). Update per
/// observed voxel: the weighted running average D <- (W D + w d) / (W + w),
/// W <- min(W + w, w_max) (Curless & Levoy 1996), the new W rounded to the weight step.
///
/// Change over time (the mine is dug): a ray that passes through voxels the map holds as
/// solid (D <= 0) in a band ahead of its own surface is free-space evidence against
/// them: their weight is eroded by carve_erosion * w per ray, and they drop out when it
/// falls under half a weight step (inside the truncation band as well, past
/// carve_inside_m). The band is carve_band_m (a few truncation widths), not the whole
/// water column, so that the cost stays bounded and distant surfaces are not eroded by
/// grazing rays. Voxels of low weight are filtered by the products.
///
/// Integration strategy: the leaves the truncation bands of a batch need are found and
/// built in parallel, and put in the trees serially (the only topology change); the rays
/// are bucketed by the tile (a column of leaves wider than a band reaches) of their hit
/// point, and tiles of one of 9 colours (tile x mod 3, tile y mod 3) are integrated in
/// parallel, each by one task marching its rays voxel by voxel (Amanatides & Woo DDA)
/// straight into the leaves. The DDA runs four rays at once in the lanes of AVX2
/// registers (with a scalar fallback giving the same voxels), and each ray's voxels are
/// then updated in turn, in ray order. Tiles of a colour are 3 apart, so no two tasks
/// write one leaf, no locks or sample buffers are needed, and the order of updates, hence
/// the result, is the same for any number of threads.
#pragma once

#include <openvdb/openvdb.h>

#include <Eigen/Core>
#include <string>
#include <vector>

namespace strata::mapping {

/// Weights as 16-bit fixed point: a voxel's weight is its code times weight_step(), the
/// smallest power of two with w_max / step <= 65535 (1/512 for the default w_max of 64);
/// the cap is w_max rounded up to the step.
/// Half the memory of a float grid (a bejanca volume: 181 MB less); the step is far below
/// any ray's weight, and a power of two keeps the stored values exact short floats, which
/// the store's codec compresses well. The average uses the code's weight, so a volume and
/// its reconstruction from the store are the same bits (a store written with float
/// weights, before 2026-12-17, reads with its weights rounded to the step).
using WeightTree = openvdb::tree::Tree4<uint16_t, 5, 4, 3>::Type;
using WeightGrid = openvdb::Grid<WeightTree>;

/// Volume settings (store settings; defaults for sonar).
struct TsdfOptions {
  double voxel_m = 0.10;
  double truncation_m = 0.50;
  float w_max = 64.0f;
  double carve_band_m = 3.0;   ///< free-space band ahead of the truncation band
  float carve_erosion = 2.0f;  ///< weight removed per free-space ray, times the ray's weight
  /// Fraction of a solid voxel's weight a free-space ray leaves (before the erosion
  /// above): a surface surveyed many times must still give way to one survey after a dig.
  float carve_keep = 0.25f;
  /// Inside the truncation band too, a voxel held solid that a ray's own measurement puts
  /// at least this far in front of its surface (well beyond the sounding noise) is eroded
  /// as above before the average: where a dig is shallower than the band (the top of a
  /// trench's walls) the old floor would otherwise outweigh the new surface. Beam
  /// sub-rays, whose distances across a sloping footprint are not measured, do not.
  double carve_inside_m = 0.20;
  /// @return false with a reason if a field is out of range.
  bool IsValid(std::string* why) const;
};

/// One scan for integration: points in the map frame seen from one origin.
struct ScanView {
  Eigen::Vector3d origin_map;
  const std::vector<Eigen::Vector3f>* points_map = nullptr;
  float weight = 1.0f;  ///< per-sensor weight factor
  /// Beam model: full -3 dB beam width, rad; 0 = ray model (one ray per point).
  double beam_width_rad = 0;
};

/// The leaf nodes (8^3 voxels) an integration changed: their origins (sorted, unique)
/// and the bounding box of the changed voxels, in index space.
struct ChangeSet {
  std::vector<openvdb::Coord> leaves;
  openvdb::CoordBBox bbox;
  bool empty() const { return leaves.empty(); }
  void Merge(const ChangeSet& other);
};

struct IntegrationStats {
  uint64_t rays = 0;             ///< rays marched (beam model: sub-rays included)
  uint64_t surface_updates = 0;  ///< voxel updates in the truncation band
  uint64_t carved = 0;           ///< solid voxels eroded by free space
  uint64_t removed = 0;          ///< of those, dropped (weight under half a step)
};

/// Not thread-safe for concurrent writes; one writer (ingest). Reads of the grids are
/// safe while no integration runs.
class TsdfVolume {
 public:
  /// @throw std::invalid_argument if `config` is invalid.
  explicit TsdfVolume(const TsdfOptions& config = {});

  /// Every point of every scan is a ray from its scan's origin (ray model), or, for a
  /// scan with a beam width, a cone (beam model): sub-rays at the measured range fill the
  /// beam's -3 dB footprint at one voxel spacing, weighted by a Gaussian beam pattern
  /// (1 on the axis, 1/2 at the footprint edge), so that a wide beam updates its real
  /// footprint (the generalized sensor model of May et al. 2014). Free-space carving
  /// runs along the beam axis only. Sub-rays are ordinary rays to the integrator below.
  IntegrationStats IntegrateRays(const std::vector<ScanView>& scans);

  /// The changes since the last call (then cleared).
  ChangeSet TakeChanges();

  const TsdfOptions& config() const { return config_; }
  openvdb::FloatGrid::ConstPtr sdf() const { return sdf_; }
  /// Weight codes; WeightOf gives the weight of one.
  WeightGrid::ConstPtr weight() const { return weight_; }
  float weight_step() const { return weight_step_; }
  float WeightOf(uint16_t code) const { return static_cast<float>(code) * weight_step_; }
  /// The smallest code whose weight is at least `w` (above 65535 if none is), so that a
  /// threshold on weights is one on codes.
  uint32_t WeightCodeAtLeast(float w) const;
  /// The code of weight `w` (rounded to the nearest step, clamped to [0, 65535]).
  uint16_t WeightCode(float w) const;
  /// Index coordinate of the voxel containing a map point.
  openvdb::Coord VoxelOf(const Eigen::Vector3d& p_map) const;
  /// Centre of a voxel in the map frame.
  Eigen::Vector3d CenterOf(const openvdb::Coord& ijk) const;
  /// Replaces the leaf at `origin` (a multiple of 8 per axis): `active` holds one bit
  /// per voxel offset (512), `sdf` and `weight` 512 values each (weights rounded to the
  /// step; those GetLeaf gave are kept exactly). Store reconstruction.
  void SetLeaf(const openvdb::Coord& origin, const uint64_t active[8], const float* sdf,
               const float* weight);
  /// Reads the leaf at `origin`; false (and all inactive background values) if absent.
  bool GetLeaf(const openvdb::Coord& origin, uint64_t active[8], float* sdf, float* weight) const;
  /// Origins of the leaves with at least one active voxel, sorted (x, then y, then z). A
  /// leaf without active voxels holds only background values and equals no leaf.
  std::vector<openvdb::Coord> AllLeaves() const;

  /// Active voxels, and their memory (both grids), bytes.
  uint64_t ActiveVoxels() const;
  uint64_t MemoryBytes() const;

 private:
  TsdfOptions config_;
  float weight_step_ = 0, inv_weight_step_ = 0, max_weight_code_ = 0;
  openvdb::FloatGrid::Ptr sdf_;
  WeightGrid::Ptr weight_;
  ChangeSet pending_;
};

}  // namespace strata::mapping
