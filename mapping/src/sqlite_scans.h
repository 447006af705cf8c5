/// @file sqlite_scans.h
/// @brief Internal: the identities of the store's scans in SQLite (table `scans`, schema
/// version 3): which scans the map already holds, whatever log or upload brought them.
#pragma once

#include <vector>

#include "sqlite_util.h"
#include "strata/mapping/store.h"

namespace strata::mapping::sqlite_scans {

/// The table and its index; idempotent (also the migration from schema version 2).
extern const char* const kSchema;

/// Inserts `scans` as `version`'s (inside the caller's transaction); a key the table has
/// already is left as it is.
Result<void> Insert(sqlite3* db, int64_t version, const std::vector<ScanId>& scans);
/// The scans with times in [t0_s, t1_s], with their versions.
Result<std::vector<StoredScan>> KeysBetween(sqlite3* db, double t0_s, double t1_s);

}  // namespace strata::mapping::sqlite_scans
