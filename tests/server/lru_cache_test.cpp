// The tile cache's bound is in real bytes: what its entries take of the heap, as glibc
// counts it (the probe found 0.9 GB held by a cache bounded at 256 MB).
#include "lru_cache.h"

#include <gtest/gtest.h>
#include <malloc.h>

#include <memory>
#include <string>
#include <vector>

namespace strata::server {
namespace {

size_t HeapInUse() { return mallinfo2().uordblks; }

/// The heap taken by `n` entries of `value_bytes` under keys like the tile service's.
void ExpectCountedLikeTheHeap(size_t n, size_t value_bytes) {
  const size_t before = HeapInUse();
  auto cache = std::make_unique<LruCache>(size_t{4} << 30);
  for (size_t i = 0; i < n; ++i) {
    const std::string key = "row:mesh/21/" + std::to_string(1000000 + i) + "/774212@12";
    cache->Put(key, std::make_shared<const std::string>(std::string(value_bytes, 'x')));
  }
  const double heap = static_cast<double>(HeapInUse() - before);
  const double counted = static_cast<double>(cache->bytes());
  EXPECT_EQ(cache->entries(), n);
  // Within 20 % of the heap either way (the index's bucket array grows in steps).
  EXPECT_GT(counted, 0.8 * heap) << value_bytes << "-byte values: counted " << counted << ", heap "
                                 << heap;
  EXPECT_LT(counted, 1.2 * heap) << value_bytes << "-byte values";
}

TEST(LruCache, CountsWhatItsEntriesTakeOfTheHeap) {
  ExpectCountedLikeTheHeap(50'000, 0);     // a row look-up that found nothing
  ExpectCountedLikeTheHeap(50'000, 32);    // a row look-up's hash
  ExpectCountedLikeTheHeap(5'000, 3'000);  // a small tile
}

TEST(LruCache, StaysWithinItsBoundInRealBytes) {
  const size_t before = HeapInUse();
  {
    LruCache cache(size_t{8} << 20);
    for (int i = 0; i < 400'000; ++i)
      cache.Put("row:dem/30/" + std::to_string(i) + "/7@1",
                std::make_shared<const std::string>(std::string(32, 'h')));
    EXPECT_LE(cache.bytes(), size_t{8} << 20);
    // The heap it holds is near its bound, not a multiple of it.
    EXPECT_LT(static_cast<double>(HeapInUse() - before), 1.25 * (8 << 20));
  }
}

}  // namespace
}  // namespace strata::server
