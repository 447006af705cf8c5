#include "strata/mapping/verify.h"

#include "strata/mapping/leaf_codec.h"

namespace strata::mapping {

VerifyReport VerifyStore(const Store& store, const SiteKey& key) {
  VerifyReport r;
  auto fail = [&](int64_t id, const std::string& why) {
    r.ok = false;
    r.first_bad = id;
    r.problem = why;
    return r;
  };
  auto versions = store.Versions();
  if (!versions) return fail(0, versions.error().message);
  Digest parent_hash{};
  int64_t parent = 0;
  for (const auto& v : *versions) {
    if (v.parent != parent)
      return fail(v.id,
                  "parent is " + std::to_string(v.parent) + ", expected " + std::to_string(parent));
    // The delta streamed through the hash: one record in memory at a time.
    DeltaHasher hasher;
    uint64_t leaves = 0;
    auto streamed = store.ForEachDeltaRecord(v.id, [&](const std::string& record) -> Result<void> {
      hasher.Add(record);
      ++leaves;
      return {};
    });
    if (!streamed) return fail(v.id, streamed.error().message);
    if (leaves != v.leaves) {
      return fail(v.id, "delta has " + std::to_string(leaves) + " leaves, metadata says " +
                            std::to_string(v.leaves));
    }
    if (hasher.Finish() != v.delta_hash)
      return fail(v.id, "delta hash does not match the stored leaves");
    auto tiles = store.TilesOfVersion(v.id, true);
    if (!tiles) return fail(v.id, tiles.error().message);
    std::vector<TileRow> rows;
    for (auto& t : *tiles) {
      if (Sha256(t.row.data.data(), t.row.data.size()) != t.row.hash)
        return fail(v.id,
                    "tile " + t.row.layer + " " + t.row.id.ToString() + " does not match its hash");
      rows.push_back(std::move(t.row));
    }
    if (TilesHash(std::move(rows)) != v.tiles_hash)
      return fail(v.id, "tiles hash does not match the stored tile rows");
    if (ComputeVersionHash(parent_hash, v) != v.hash)
      return fail(v.id, "version hash does not match its content");
    if (!key.Verify(std::string(v.hash.begin(), v.hash.end()), v.signature)) {
      return fail(v.id, "signature does not verify with the site's public key");
    }
    parent_hash = v.hash;
    parent = v.id;
    ++r.versions;
  }
  return r;
}

}  // namespace strata::mapping
