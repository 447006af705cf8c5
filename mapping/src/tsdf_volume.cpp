/// @file tsdf_volume.cpp
/// @brief The volume: settings, weight codes, leaf access; the integrator is in
/// tsdf_integrate.cpp.
#include "strata/mapping/tsdf_volume.h"

#include <algorithm>
#include <cmath>
#include <cstring>
#include <iterator>
#include <stdexcept>

#include "tsdf_traverse.h"

namespace strata::mapping {
namespace {

using Leaf = detail::Leaf;
using WeightLeaf = WeightTree::LeafNodeType;

bool LeafLess(const openvdb::Coord& a, const openvdb::Coord& b) {
  if (a.x() != b.x()) return a.x() < b.x();
  if (a.y() != b.y()) return a.y() < b.y();
  return a.z() < b.z();
}

}  // namespace

bool TsdfOptions::IsValid(std::string* why) const {
  auto fail = [&](const char* m) {
    if (why) *why = m;
    return false;
  };
  if (!(voxel_m > 0.001 && voxel_m < 100)) return fail("voxel_m must be in (0.001, 100)");
  if (!(truncation_m >= voxel_m)) return fail("truncation_m must be at least one voxel");
  if (!(w_max >= 1e-6f && w_max <= 1e9f)) return fail("w_max must be in [1e-6, 1e9]");
  if (!(carve_band_m >= 0)) return fail("carve_band_m must be >= 0");
  if (!(carve_erosion >= 0)) return fail("carve_erosion must be >= 0");
  if (!(carve_keep >= 0 && carve_keep <= 1)) return fail("carve_keep must be in [0, 1]");
  if (!(carve_inside_m > 0)) return fail("carve_inside_m must be > 0");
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

TsdfVolume::TsdfVolume(const TsdfOptions& config) : config_(config) {
  std::string why;
  if (!config.IsValid(&why)) throw std::invalid_argument("TSDF config: " + why);
  openvdb::initialize();
  const auto xform = openvdb::math::Transform::createLinearTransform(config.voxel_m);
  sdf_ = openvdb::FloatGrid::create(static_cast<float>(config.truncation_m));
  sdf_->setTransform(xform);
  sdf_->setName("sdf");
  sdf_->setGridClass(openvdb::GRID_LEVEL_SET);
  weight_ = WeightGrid::create(0);
  weight_->setTransform(xform->copy());
  weight_->setName("weight");
  // The smallest power of two that holds w_max in 16 bits.
  int e = static_cast<int>(std::ceil(std::log2(double(config.w_max) / 65535.0)));
  while (std::ldexp(65535.0, e) < config.w_max) ++e;
  weight_step_ = static_cast<float>(std::ldexp(1.0, e));
  inv_weight_step_ = static_cast<float>(std::ldexp(1.0, -e));
  // The cap as a code: the step at or above w_max (<= 65535 by the choice above), so that
  // a capped voxel passes a threshold of w_max.
  max_weight_code_ = static_cast<float>(std::ceil(double(config.w_max) * std::ldexp(1.0, -e)));
}

uint32_t TsdfVolume::WeightCodeAtLeast(float w) const {
  if (!(w > 0)) return 0;
  const double code = std::ceil(double(w) / weight_step_);
  return code > 65536.0 ? 65536u : static_cast<uint32_t>(code);
}

uint16_t TsdfVolume::WeightCode(float w) const {
  if (!(w > 0)) return 0;  // NaN too
  return static_cast<uint16_t>(std::min(65535.0f, w * inv_weight_step_ + 0.5f));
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

void TsdfVolume::SetLeaf(const openvdb::Coord& origin, const uint64_t active[8], const float* sdf,
                         const float* weight) {
  Leaf* ls = sdf_->tree().touchLeaf(origin);
  WeightLeaf* lw = weight_->tree().touchLeaf(origin);
  // Whole buffers and mask words at once (the values of the canonical record).
  std::memcpy(ls->buffer().data(), sdf, Leaf::SIZE * sizeof(float));
  uint16_t* codes = lw->buffer().data();
  for (openvdb::Index i = 0; i < Leaf::SIZE; ++i) {
    // An active voxel keeps a weight: a record of a store written with float weights can
    // hold one under half a step.
    const bool on = (active[i >> 6] >> (i & 63)) & 1u;
    codes[i] = WeightCode(weight[i]);
    if (on && codes[i] == 0 && weight[i] > 0) codes[i] = 1;
  }
  for (openvdb::Index w = 0; w < Leaf::NodeMaskType::WORD_COUNT; ++w) {
    ls->getValueMask().template getWord<uint64_t>(w) = active[w];
    lw->getValueMask().template getWord<uint64_t>(w) = active[w];
  }
}

bool TsdfVolume::GetLeaf(const openvdb::Coord& origin, uint64_t active[8], float* sdf,
                         float* weight) const {
  const Leaf* ls = sdf_->tree().probeConstLeaf(origin);
  const WeightLeaf* lw = weight_->tree().probeConstLeaf(origin);
  for (int k = 0; k < 8; ++k) active[k] = 0;
  for (openvdb::Index i = 0; i < Leaf::SIZE; ++i) {
    sdf[i] = ls ? ls->getValue(i) : sdf_->background();
    weight[i] = lw ? WeightOf(lw->getValue(i)) : 0.0f;
    if (ls && ls->isValueOn(i)) active[i >> 6] |= uint64_t{1} << (i & 63);
  }
  return ls != nullptr;
}

std::vector<openvdb::Coord> TsdfVolume::AllLeaves() const {
  std::vector<openvdb::Coord> out;
  for (auto it = sdf_->tree().cbeginLeaf(); it; ++it) {
    if (!it->isEmpty()) out.push_back(it->origin());
  }
  std::sort(out.begin(), out.end(), LeafLess);
  return out;
}

ChangeSet TsdfVolume::TakeChanges() {
  ChangeSet out = std::move(pending_);
  pending_ = ChangeSet{};
  return out;
}

}  // namespace strata::mapping
