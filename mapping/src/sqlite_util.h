/// @file sqlite_util.h
/// @brief Internal: the small SQLite helpers the store's source files share.
#pragma once

#include <sqlite3.h>

#include <cerrno>
#include <cstring>
#include <string>

#include "strata/result.h"

namespace strata::mapping {

/// `what`: SQLite's message, and the operating system's error when SQLite has one.
inline Error SqlError(sqlite3* db, const std::string& what) {
  std::string m = what + ": " + sqlite3_errmsg(db);
  const int rc = sqlite3_errcode(db), os = sqlite3_system_errno(db);
  if (os != 0 && (rc == SQLITE_IOERR || rc == SQLITE_CANTOPEN || rc == SQLITE_FULL))
    m += std::string(" (") + std::strerror(os) + ")";
  return MakeError(ErrorCode::kIo, m);
}

/// A prepared statement, finalized on scope exit.
struct Stmt {
  sqlite3_stmt* s = nullptr;
  Stmt(sqlite3* db, const char* sql) { sqlite3_prepare_v2(db, sql, -1, &s, nullptr); }
  ~Stmt() { sqlite3_finalize(s); }
  Stmt(const Stmt&) = delete;
  Stmt& operator=(const Stmt&) = delete;
  explicit operator bool() const { return s != nullptr; }
};

/// A blob column as bytes (a zero-length blob is NULL to SQLite).
inline std::string BlobColumn(sqlite3_stmt* s, int c) {
  const auto* p = static_cast<const char*>(sqlite3_column_blob(s, c));
  const int n = sqlite3_column_bytes(s, c);
  return p && n > 0 ? std::string(p, static_cast<size_t>(n)) : std::string();
}

}  // namespace strata::mapping
