/// @file sqlite_scans.cpp
/// @brief The store's scan identities in SQLite (sqlite_scans.h).
#include "sqlite_scans.h"

#include <cstring>

namespace strata::mapping::sqlite_scans {

const char* const kSchema = R"sql(
CREATE TABLE IF NOT EXISTS scans(key BLOB PRIMARY KEY, version INTEGER NOT NULL,
  t REAL NOT NULL) WITHOUT ROWID;
CREATE INDEX IF NOT EXISTS scans_t ON scans(t);
)sql";

Result<void> Insert(sqlite3* db, int64_t version, const std::vector<ScanId>& scans) {
  if (scans.empty()) return {};
  Stmt st(db, "INSERT OR IGNORE INTO scans VALUES(?, ?, ?)");
  if (!st) return SqlError(db, "prepare scan insert");
  for (const ScanId& s : scans) {
    sqlite3_reset(st.s);
    sqlite3_bind_blob(st.s, 1, s.key.data(), static_cast<int>(s.key.size()), SQLITE_STATIC);
    sqlite3_bind_int64(st.s, 2, version);
    sqlite3_bind_double(st.s, 3, s.t_s);
    if (sqlite3_step(st.s) != SQLITE_DONE)
      return SqlError(db, "insert the scans of version " + std::to_string(version));
  }
  return {};
}

Result<std::vector<StoredScan>> KeysBetween(sqlite3* db, double t0_s, double t1_s) {
  Stmt st(db, "SELECT key, version FROM scans WHERE t >= ? AND t <= ?");
  if (!st) return SqlError(db, "prepare scan query");
  sqlite3_bind_double(st.s, 1, t0_s);
  sqlite3_bind_double(st.s, 2, t1_s);
  std::vector<StoredScan> out;
  int rc;
  while ((rc = sqlite3_step(st.s)) == SQLITE_ROW) {
    StoredScan s;
    if (sqlite3_column_bytes(st.s, 0) != static_cast<int>(s.key.size()))
      return MakeError(ErrorCode::kCorrupt, "a scan key of the wrong size in table scans");
    std::memcpy(s.key.data(), sqlite3_column_blob(st.s, 0), s.key.size());
    s.version = sqlite3_column_int64(st.s, 1);
    out.push_back(s);
  }
  if (rc != SQLITE_DONE) return SqlError(db, "read the scans");
  return out;
}

}  // namespace strata::mapping::sqlite_scans
