/// @file tsdf_leaf_cache.h
/// @brief Internal to tsdf_integrate.cpp: a thread's cache of the leaf pairs the march
/// writes into.
#pragma once

#include <cstdint>
#include <vector>

#include "strata/mapping/tsdf_volume.h"
#include "tsdf_traverse.h"

namespace strata::mapping::detail {

using WeightLeaf = WeightTree::LeafNodeType;

/// A thread's direct-mapped cache of the leaf pairs (sdf, weight) it has looked up in one
/// IntegrateRays call, with their buffers: a hit skips both trees' accessors. Valid for
/// the march only, while no leaf is added or removed.
class LeafCache {
 public:
  struct Entry {
    uint64_t key = ~uint64_t{0};  // never a LeafKey (63 bits used)
    Leaf* sdf = nullptr;
    WeightLeaf* w = nullptr;
    float* dv = nullptr;  // values and active masks' words, all null unless both leaves exist
    uint16_t* wv = nullptr;
    uint64_t* sm = nullptr;
    uint64_t* wm = nullptr;
    bool recorded = false;  // in the thread's list of leaves written (since the fill)
  };
  LeafCache() : slots_(size_t{1} << kBits) {}
  Entry& At(uint64_t key) { return slots_[(key * 0x9E3779B97F4A7C15ull) >> (64 - kBits)]; }
  /// Looks the leaf pair of `key` up in the trees into its slot. Out of line: the march's
  /// loop calls it on a miss only, mostly a leaf's first visit. (It takes the key alone: a
  /// coordinate passed by reference would be stored and reloaded on every leaf entered.)
  template <class SdfAccessor, class WeightAccessor>
  [[gnu::noinline]] Entry& Fill(uint64_t key, SdfAccessor& sdf_acc, WeightAccessor& w_acc) {
    Entry& e = At(key);
    e.key = key;
    e.recorded = false;
    const openvdb::Coord ijk = LeafOriginOfKey(key);
    e.sdf = sdf_acc.probeLeaf(ijk);
    e.w = e.sdf ? w_acc.probeLeaf(ijk) : nullptr;
    const bool both = e.sdf && e.w;
    e.dv = both ? e.sdf->buffer().data() : nullptr;
    e.wv = both ? e.w->buffer().data() : nullptr;
    e.sm = both ? &e.sdf->getValueMask().template getWord<uint64_t>(0) : nullptr;
    e.wm = both ? &e.w->getValueMask().template getWord<uint64_t>(0) : nullptr;
    // Waiting for the leaf buffers' cache lines is most of the march's time: on a miss
    // (mostly a leaf's first visit), ask for all of them at once (a band covers most of
    // the leaf, and the rays after this one will need the rest).
    if (e.dv && e.wv) {
      for (int i = 0; i < int(Leaf::SIZE); i += 64 / int(sizeof(float))) {
        __builtin_prefetch(e.dv + i, 1);
      }
      for (int i = 0; i < int(Leaf::SIZE); i += 64 / int(sizeof(uint16_t))) {
        __builtin_prefetch(e.wv + i, 1);
      }
    }
    return e;
  }

 private:
  static constexpr int kBits = 10;
  std::vector<Entry> slots_;
};

}  // namespace strata::mapping::detail
