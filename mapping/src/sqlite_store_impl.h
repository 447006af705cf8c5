/// @file sqlite_store_impl.h
/// @brief Internal: what sqlite_store.cpp (the store's queries and commits) and
/// sqlite_open.cpp (creating and opening a store) share.
#pragma once

#include <sqlite3.h>

#include <filesystem>
#include <memory>
#include <optional>
#include <string>

#include "strata/mapping/signing.h"
#include "strata/mapping/store.h"

namespace strata::mapping::sqlite_store {

/// The store over the open database `db` of the store in `dir`; it closes `db` and
/// `lock_fd` (the writer lock, -1 if none). Without `key` it is read-only.
std::unique_ptr<Store> Make(std::string dir, sqlite3* db, SiteSettings site, std::string public_pem,
                            std::optional<SiteKey> key, int lock_fd);

/// Why a write into the store in `dir` failed, as far as can be told: a file size limit
/// (ulimit -f) reached, a full file system, or else a device error.
std::string WriteFailureCause(const std::filesystem::path& dir);

}  // namespace strata::mapping::sqlite_store
