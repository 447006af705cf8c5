/// @file verify.h
/// @brief Re-derives a store's hash chain, every delta and tiles hash and every signature.
#pragma once

#include <string>

#include "strata/mapping/signing.h"
#include "strata/mapping/store.h"

namespace strata::mapping {

struct VerifyReport {
  bool ok = true;
  int64_t versions = 0;   ///< checked
  int64_t first_bad = 0;  ///< 0 if none
  std::string problem;    ///< what failed at first_bad
};

/// Checks, version by version: the parent link, the delta hash recomputed from the stored
/// leaves, the leaf count, every tile row's content hash and the tiles hash (store.h
/// TilesHash) recomputed from them, the version hash recomputed from the parent's hash and the
/// canonical metadata, and the Ed25519 signature with `key` (the site's public key).
VerifyReport VerifyStore(const Store& store, const SiteKey& key);

}  // namespace strata::mapping
