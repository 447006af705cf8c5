/// @file head.h
/// @brief The signed head of a store's history, for auditors to keep: the latest
/// version's id and hash, its commit time, and the site's Ed25519 signature of that hash
/// (made at commit, so anyone holding the site's public key can check a head, and no
/// server needs the private key to hand one out).
///
/// Verification alone cannot see a rollback: a store whose newest versions were deleted
/// still has a valid chain. An auditor who kept a head can: CheckHead fails when the
/// store no longer reaches it (that version is gone) or reaches another history (its
/// hash differs). `strata versions --head`, `GET /api/v1/head`, `strata verify --head`.
///
/// The JSON (HeadJson):
/// @code
/// {"format":"strata-head/1","site":"...","version":N,"hash":"<64 hex>",
///  "commit_time_s":T,"signature_ed25519":"<128 hex>"}
/// @endcode
#pragma once

#include <string>

#include "strata/mapping/signing.h"
#include "strata/mapping/store.h"
#include "strata/mapping/version.h"
#include "strata/result.h"

namespace strata::mapping {

struct Head {
  std::string site;
  int64_t version = 0;
  Digest hash{};
  double commit_time_s = 0;
  std::string signature;  ///< 64 raw bytes: Ed25519 over `hash`
};

/// The head of `v` (a committed version) in site `site`.
Head HeadOf(const VersionRecord& v, const std::string& site);
std::string HeadJson(const Head& head);
/// Parses HeadJson's text. Errors (kInvalidArgument) name the field that is missing or
/// malformed.
Result<Head> ParseHead(const std::string& json);

/// Whether `store` still reaches `head`: its signature verifies with `key` (else
/// kInvalidArgument: not this site's head), the store has that version (else kCorrupt:
/// the history was rolled back, naming the store's latest version) with that hash (else
/// kCorrupt: the history was rewritten).
Result<void> CheckHead(const Store& store, const SiteKey& key, const Head& head);

}  // namespace strata::mapping
