/// @file sqlite_tiles.h
/// @brief Internal: the store's tile rows in SQLite (table `tiles`, schema version 2).
#pragma once

#include <optional>
#include <string>
#include <vector>

#include "sqlite_util.h"
#include "strata/mapping/store.h"

namespace strata::mapping::sqlite_tiles {

/// The table and its index; idempotent (also the migration from schema version 1).
extern const char* const kSchema;

/// Inserts `rows` as `version`'s (inside the caller's transaction).
Result<void> Insert(sqlite3* db, int64_t version, const std::vector<TileRow>& rows);
/// The newest row of the tile with version <= `version`; nullopt if none or removed.
Result<std::optional<TileRow>> Get(sqlite3* db, const std::string& layer, const TileId& id,
                                   int64_t version);
/// The rows of one version, sorted by (layer, z, x, y).
Result<std::vector<Store::RowInfo>> OfVersion(sqlite3* db, int64_t version, bool with_data);
/// The index range of the rows of `layer` at zoom `z`, nullopt if none.
Result<std::optional<TileRange>> Extent(sqlite3* db, const std::string& layer, int z);

}  // namespace strata::mapping::sqlite_tiles
