#include "sqlite_tiles.h"

#include <algorithm>
#include <cstring>

namespace strata::mapping {

Digest TilesHash(std::vector<TileRow> rows) {
  if (rows.empty()) return Digest{};
  std::sort(rows.begin(), rows.end(), [](const TileRow& a, const TileRow& b) {
    return std::tie(a.layer, a.id) < std::tie(b.layer, b.id);
  });
  std::string buf;
  auto le32 = [&](int v) {
    const uint32_t u = static_cast<uint32_t>(v);
    for (int k = 0; k < 4; ++k) buf += static_cast<char>(u >> (8 * k) & 255);
  };
  for (const auto& r : rows) {
    buf += r.layer;
    buf += '\0';
    le32(r.id.z);
    le32(r.id.x);
    le32(r.id.y);
    buf.append(r.hash.begin(), r.hash.end());
  }
  return Sha256(buf.data(), buf.size());
}

namespace sqlite_tiles {

const char* const kSchema = R"sql(
CREATE TABLE IF NOT EXISTS tiles(layer TEXT NOT NULL, z INTEGER NOT NULL, x INTEGER NOT NULL,
  y INTEGER NOT NULL, version INTEGER NOT NULL, hash BLOB NOT NULL, data BLOB NOT NULL,
  PRIMARY KEY(layer, z, x, y, version));
CREATE INDEX IF NOT EXISTS tiles_version ON tiles(version);
)sql";

namespace {

Result<Digest> HashColumn(sqlite3_stmt* s, int c, const std::string& where) {
  Digest d{};
  if (sqlite3_column_bytes(s, c) != 32)
    return MakeError(ErrorCode::kCorrupt, "tile row " + where + ": malformed hash");
  std::memcpy(d.data(), sqlite3_column_blob(s, c), 32);
  return d;
}

}  // namespace

Result<void> Insert(sqlite3* db, int64_t version, const std::vector<TileRow>& rows) {
  Stmt st(db, "INSERT INTO tiles VALUES(?,?,?,?,?,?,?)");
  if (!st) return SqlError(db, "prepare tile insert");
  for (const auto& r : rows) {
    sqlite3_reset(st.s);
    sqlite3_bind_text(st.s, 1, r.layer.c_str(), -1, SQLITE_TRANSIENT);
    sqlite3_bind_int(st.s, 2, r.id.z);
    sqlite3_bind_int(st.s, 3, r.id.x);
    sqlite3_bind_int(st.s, 4, r.id.y);
    sqlite3_bind_int64(st.s, 5, version);
    sqlite3_bind_blob(st.s, 6, r.hash.data(), 32, SQLITE_TRANSIENT);
    sqlite3_bind_blob(st.s, 7, r.data.data(), static_cast<int>(r.data.size()), SQLITE_TRANSIENT);
    if (sqlite3_step(st.s) != SQLITE_DONE)
      return SqlError(db, "insert tile " + r.layer + " " + r.id.ToString());
  }
  return {};
}

Result<std::optional<TileRow>> Get(sqlite3* db, const std::string& layer, const TileId& id,
                                   int64_t version) {
  Stmt st(db,
          "SELECT version, hash, data FROM tiles WHERE layer = ? AND z = ? AND x = ? AND y = ? "
          "AND version <= ? ORDER BY version DESC LIMIT 1");
  if (!st) return SqlError(db, "prepare tile query");
  sqlite3_bind_text(st.s, 1, layer.c_str(), -1, SQLITE_TRANSIENT);
  sqlite3_bind_int(st.s, 2, id.z);
  sqlite3_bind_int(st.s, 3, id.x);
  sqlite3_bind_int(st.s, 4, id.y);
  sqlite3_bind_int64(st.s, 5, version);
  const int rc = sqlite3_step(st.s);
  if (rc == SQLITE_DONE) return std::optional<TileRow>();
  if (rc != SQLITE_ROW) return SqlError(db, "read tile " + layer + " " + id.ToString());
  TileRow r;
  r.layer = layer;
  r.id = id;
  r.version = sqlite3_column_int64(st.s, 0);
  auto h = HashColumn(st.s, 1, layer + " " + id.ToString());
  if (!h) return h.error();
  r.hash = *h;
  r.data = BlobColumn(st.s, 2);
  if (r.data.empty()) return std::optional<TileRow>();  // removed by that version
  return std::optional<TileRow>(std::move(r));
}

Result<std::vector<Store::RowInfo>> OfVersion(sqlite3* db, int64_t version, bool with_data) {
  Stmt st(db, with_data ? "SELECT layer, z, x, y, hash, length(data), data FROM tiles WHERE "
                          "version = ? ORDER BY layer, z, x, y"
                        : "SELECT layer, z, x, y, hash, length(data) FROM tiles WHERE "
                          "version = ? ORDER BY layer, z, x, y");
  if (!st) return SqlError(db, "prepare tile list");
  sqlite3_bind_int64(st.s, 1, version);
  std::vector<Store::RowInfo> out;
  int rc;
  while ((rc = sqlite3_step(st.s)) == SQLITE_ROW) {
    Store::RowInfo info;
    TileRow& r = info.row;
    r.layer = reinterpret_cast<const char*>(sqlite3_column_text(st.s, 0));
    r.id = {sqlite3_column_int(st.s, 1), sqlite3_column_int(st.s, 2), sqlite3_column_int(st.s, 3)};
    r.version = version;
    auto h = HashColumn(st.s, 4, r.layer + " " + r.id.ToString());
    if (!h) return h.error();
    r.hash = *h;
    info.removed = sqlite3_column_int64(st.s, 5) == 0;
    if (with_data) r.data = BlobColumn(st.s, 6);
    out.push_back(std::move(info));
  }
  if (rc != SQLITE_DONE) return SqlError(db, "list tiles of version " + std::to_string(version));
  return out;
}

Result<std::optional<TileRange>> Extent(sqlite3* db, const std::string& layer, int z) {
  Stmt st(db, "SELECT min(x), max(x), min(y), max(y) FROM tiles WHERE layer = ? AND z = ?");
  if (!st) return SqlError(db, "prepare tile extent");
  sqlite3_bind_text(st.s, 1, layer.c_str(), -1, SQLITE_TRANSIENT);
  sqlite3_bind_int(st.s, 2, z);
  if (sqlite3_step(st.s) != SQLITE_ROW) return SqlError(db, "tile extent");
  if (sqlite3_column_type(st.s, 0) == SQLITE_NULL) return std::optional<TileRange>();
  TileRange r;
  r.z = z;
  r.x0 = sqlite3_column_int(st.s, 0);
  r.x1 = sqlite3_column_int(st.s, 1);
  r.y0 = sqlite3_column_int(st.s, 2);
  r.y1 = sqlite3_column_int(st.s, 3);
  return std::optional<TileRange>(r);
}

}  // namespace sqlite_tiles
}  // namespace strata::mapping
