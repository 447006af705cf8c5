/// @file tsdf_batch.cpp
/// @brief The stages of TsdfVolume::IntegrateRays done once per batch (tsdf_batch.h).
#include "tsdf_batch.h"

#include <tbb/parallel_for.h>
#include <tbb/parallel_sort.h>

#include <algorithm>
#include <unordered_map>

namespace strata::mapping::detail {

void OrderByTile(const Batch& b, TileOrder& out) {
  std::vector<uint32_t>& order = out.order;
  std::vector<Tile>& tiles = out.tiles;
  std::vector<uint32_t> tile_of(b.n_rays);
  // A batch has some hundreds of tiles and neighbouring rays mostly share one, so the map
  // is rarely asked.
  std::unordered_map<uint64_t, uint32_t> index;
  std::vector<size_t> count;
  uint64_t last_key = 0;
  uint32_t last = 0;
  bool have_last = false;  // every key is possible (tile (-1, -1) is all ones)
  for (size_t i = 0; i < b.n_rays; ++i) {
    const Ray& ray = b.rays[i];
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
  order.resize(b.valid_rays);
  for (size_t i = 0; i < b.n_rays; ++i) {
    if (b.rays[i].tx != kNoTile) order[tiles[tile_of[i]].end++] = static_cast<uint32_t>(i);
  }
}

std::vector<uint64_t> FindMissingLeaves(const KeyLists& needed, const openvdb::FloatGrid& sdf) {
  std::vector<uint64_t> missing;
  KeyLists found;
  std::vector<const std::vector<uint64_t>*> lists;
  for (const auto& keys : needed) lists.push_back(&keys);
  tbb::parallel_for(size_t{0}, lists.size(), [&](size_t l) {
    const auto& keys = *lists[l];
    tbb::parallel_for(tbb::blocked_range<size_t>(0, keys.size(), 4096), [&](const auto& range) {
      auto acc = sdf.getConstAccessor();
      auto& out = found.local();
      for (size_t i = range.begin(); i != range.end(); ++i) {
        if (!acc.probeConstLeaf(LeafOriginOfKey(keys[i]))) out.push_back(keys[i]);
      }
    });
  });
  for (const auto& v : found) missing.insert(missing.end(), v.begin(), v.end());
  return missing;
}

void AddLeaves(std::vector<uint64_t> missing, openvdb::FloatGrid& sdf, WeightGrid& weight) {
  using WeightLeaf = WeightTree::LeafNodeType;
  tbb::parallel_sort(missing.begin(), missing.end());
  missing.erase(std::unique(missing.begin(), missing.end()), missing.end());
  std::vector<std::unique_ptr<Leaf>> new_leaves(missing.size());
  std::vector<std::unique_ptr<WeightLeaf>> new_wleaves(missing.size());
  tbb::parallel_for(tbb::blocked_range<size_t>(0, missing.size(), 256), [&](const auto& range) {
    auto sdf_acc = sdf.getConstAccessor();
    auto w_acc = weight.getConstAccessor();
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
  auto sdf_acc = sdf.getAccessor();
  auto w_acc = weight.getAccessor();
  // Released only once a tree owns it (addLeaf can throw making a branch).
  for (size_t i = 0; i < missing.size(); ++i) {
    sdf_acc.addLeaf(new_leaves[i].get());
    new_leaves[i].release();
    w_acc.addLeaf(new_wleaves[i].get());
    new_wleaves[i].release();
  }
}

}  // namespace strata::mapping::detail
