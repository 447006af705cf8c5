// The leaves of an OpenVDB tree that meet a box, found by descending only the internal
// nodes that meet it (a loop over every leaf visits the whole map for one tile).
#pragma once

#include <openvdb/openvdb.h>

namespace strata::mapping {

/// Calls f(leaf) for every allocated leaf of `tree` whose bounding box meets `box`.
template <class TreeT, class F>
void ForEachLeafIn(const TreeT& tree, const openvdb::CoordBBox& box, F&& f) {
  for (auto n2 = tree.root().cbeginChildOn(); n2; ++n2) {
    if (!box.hasOverlap(n2->getNodeBoundingBox())) continue;
    for (auto n1 = n2->cbeginChildOn(); n1; ++n1) {
      if (!box.hasOverlap(n1->getNodeBoundingBox())) continue;
      for (auto leaf = n1->cbeginChildOn(); leaf; ++leaf)
        if (box.hasOverlap(leaf->getNodeBoundingBox())) f(*leaf);
    }
  }
}

}  // namespace strata::mapping
