// Creating and opening a store: the schema and its migration, the writer lock, the site
// key, a crash-safe creation, read-only stores.
#include <fcntl.h>
#include <sqlite3.h>
#include <sys/file.h>
#include <sys/resource.h>
#include <sys/stat.h>
#include <sys/statvfs.h>
#include <unistd.h>

#include <cctype>
#include <cerrno>
#include <cstdio>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <nlohmann/json.hpp>
#include <optional>

#include "sqlite_scans.h"
#include "sqlite_store_impl.h"
#include "sqlite_tiles.h"
#include "sqlite_util.h"
#include "strata/mapping/signing.h"
#include "strata/mapping/store.h"

namespace strata::mapping {
namespace {

namespace fs = std::filesystem;
using nlohmann::json;

/// 1: versions, deltas, checkpoints. 2: tile rows (sqlite_tiles.h). 3: scan identities
/// (sqlite_scans.h). A writer adds what an older store lacks when it opens it.
constexpr int kSchemaVersion = 3;

const char* kSchema = R"sql(
CREATE TABLE meta(key TEXT PRIMARY KEY, value TEXT NOT NULL);
CREATE TABLE versions(
  id INTEGER PRIMARY KEY, parent INTEGER NOT NULL, commit_time REAL NOT NULL,
  data_t0 REAL NOT NULL, data_t1 REAL NOT NULL, vehicle TEXT NOT NULL, log_name TEXT NOT NULL,
  log_sha256 TEXT NOT NULL, software TEXT NOT NULL, parameters TEXT NOT NULL,
  calibration TEXT NOT NULL, pings INTEGER NOT NULL, points INTEGER NOT NULL,
  rejected INTEGER NOT NULL, bbox TEXT NOT NULL, leaves INTEGER NOT NULL,
  delta_hash TEXT NOT NULL, tiles_hash TEXT NOT NULL, hash TEXT NOT NULL, signature BLOB NOT NULL);
CREATE INDEX versions_log ON versions(log_sha256);
CREATE TABLE deltas(version INTEGER NOT NULL, x INTEGER NOT NULL, y INTEGER NOT NULL,
  z INTEGER NOT NULL, data BLOB NOT NULL, PRIMARY KEY(version, x, y, z));
CREATE TABLE checkpoints(version INTEGER NOT NULL, x INTEGER NOT NULL, y INTEGER NOT NULL,
  z INTEGER NOT NULL, data BLOB NOT NULL, PRIMARY KEY(version, x, y, z));
)sql";

json SiteJson(const SiteSettings& s) {
  return {{"name", s.name},
          {"origin",
           {{"lat_deg", s.origin_lat_deg}, {"lon_deg", s.origin_lon_deg}, {"h_m", s.origin_h_m}}},
          {"vertical_datum", s.vertical_datum},
          {"water_level_m", s.water_level_m},
          {"projected_crs", s.projected_crs},
          {"tsdf",
           {{"voxel_m", s.tsdf.voxel_m},
            {"truncation_m", s.tsdf.truncation_m},
            {"w_max", s.tsdf.w_max},
            {"carve_band_m", s.tsdf.carve_band_m},
            {"carve_erosion", s.tsdf.carve_erosion}}},
          {"checkpoint_every", s.checkpoint_every}};
}

SiteSettings SiteFromJson(const json& j) {
  SiteSettings s;
  s.name = j.at("name");
  s.origin_lat_deg = j.at("origin").at("lat_deg");
  s.origin_lon_deg = j.at("origin").at("lon_deg");
  s.origin_h_m = j.at("origin").at("h_m");
  s.vertical_datum = j.at("vertical_datum");
  s.water_level_m = j.at("water_level_m");
  s.projected_crs = j.at("projected_crs");
  const auto& t = j.at("tsdf");
  s.tsdf.voxel_m = t.at("voxel_m");
  s.tsdf.truncation_m = t.at("truncation_m");
  s.tsdf.w_max = t.at("w_max");
  s.tsdf.carve_band_m = t.at("carve_band_m");
  s.tsdf.carve_erosion = t.at("carve_erosion");
  s.checkpoint_every = j.at("checkpoint_every");
  return s;
}

/// A `file:` URI of a path (percent-encoding what a URI path may not hold).
std::string FileUri(const fs::path& p) {
  std::string out = "file:";
  for (const unsigned char c : p.string()) {
    if (std::isalnum(c) || std::strchr("/-._~", c)) {
      out += static_cast<char>(c);
    } else {
      char b[4];
      std::snprintf(b, sizeof b, "%%%02X", c);
      out += b;
    }
  }
  return out;
}

Result<sqlite3*> OpenDb(const fs::path& path, bool read) {
  sqlite3* db = nullptr;
  if (sqlite3_open_v2(path.c_str(), &db, SQLITE_OPEN_READWRITE, nullptr) != SQLITE_OK) {
    Error e = SqlError(db, "open " + path.string());
    sqlite3_close(db);
    return e;
  }
  sqlite3_busy_timeout(db, 5000);
  // WAL: readers never block the writer; FULL sync: a committed version survives power loss.
  sqlite3_exec(db, "PRAGMA journal_mode=WAL; PRAGMA synchronous=FULL; PRAGMA foreign_keys=ON;",
               nullptr, nullptr, nullptr);
  if (read && sqlite3_exec(db, "SELECT count(*) FROM sqlite_master", nullptr, nullptr, nullptr) !=
                  SQLITE_OK) {
    // A reader that may not write the store's directory (a read-only copy for an auditor,
    // a read-only mount) cannot make the WAL's shared-memory file. Without a -wal file all
    // of the store is in the database file, which is then read as immutable.
    std::error_code ec;
    if (!fs::exists(path.string() + "-wal", ec) &&
        ::access(path.parent_path().c_str(), W_OK) != 0) {
      sqlite3_close(db);
      db = nullptr;
      const std::string uri = FileUri(path) + "?immutable=1";
      if (sqlite3_open_v2(uri.c_str(), &db, SQLITE_OPEN_READONLY | SQLITE_OPEN_URI, nullptr) !=
          SQLITE_OK) {
        Error e = SqlError(db, "open " + path.string() + " read-only");
        sqlite3_close(db);
        return e;
      }
    }
  }
  return db;
}

Result<int> TakeWriterLock(const fs::path& dir) {
  const fs::path lock = dir / "writer.lock";
  const int fd = ::open(lock.c_str(), O_RDWR | O_CREAT | O_CLOEXEC, 0644);
  if (fd < 0) {
    const int e = errno;
    const bool ro = e == EACCES || e == EROFS || e == EPERM;
    return MakeError(ErrorCode::kIo,
                     "store " + dir.string() + (ro ? " is read-only for this process" : "") +
                         ": cannot open " + lock.string() + " for writing: " + std::strerror(e));
  }
  if (flock(fd, LOCK_EX | LOCK_NB) != 0) {
    close(fd);
    return MakeError(ErrorCode::kConflict, "store " + dir.string() +
                                               " is being written by another process (" +
                                               lock.string() + " is locked)");
  }
  return fd;
}

Result<std::string> MetaValue(sqlite3* db, const char* key) {
  Stmt st(db, "SELECT value FROM meta WHERE key = ?");
  if (!st) return SqlError(db, "read meta");
  sqlite3_bind_text(st.s, 1, key, -1, SQLITE_STATIC);
  if (sqlite3_step(st.s) != SQLITE_ROW)
    return MakeError(ErrorCode::kCorrupt, std::string("store meta has no '") + key + "'");
  return std::string(reinterpret_cast<const char*>(sqlite3_column_text(st.s, 0)));
}

}  // namespace

std::string sqlite_store::WriteFailureCause(const fs::path& dir) {
  rlimit limit{};
  if (getrlimit(RLIMIT_FSIZE, &limit) == 0 && limit.rlim_cur != RLIM_INFINITY) {
    for (const char* f : {"store.sqlite", "store.sqlite-wal", "store.sqlite-journal"}) {
      std::error_code ec;
      const auto size = fs::file_size(dir / f, ec);
      if (!ec && size + (1u << 20) >= limit.rlim_cur)
        return "the file size limit of " + std::to_string(limit.rlim_cur) +
               " bytes (ulimit -f) was reached by " + (dir / f).string();
    }
  }
  struct statvfs st {};
  if (statvfs(dir.c_str(), &st) == 0) {
    const uint64_t free_bytes = uint64_t{st.f_bavail} * st.f_frsize;
    if (free_bytes < (64u << 20))
      return "the disk is full: " + std::to_string(free_bytes) +
             " bytes free on the store's file system";
    if (st.f_files > 0 && st.f_favail == 0) return "the disk is full: no free inodes";
  }
  return "a write to the disk failed: the disk may be full or failing";
}

Result<std::unique_ptr<Store>> CreateSqliteStore(const std::string& dir_s,
                                                 const SiteSettings& site) {
  const fs::path dir(dir_s);
  std::error_code ec;
  fs::create_directories(dir, ec);
  if (ec) return MakeError(ErrorCode::kIo, "cannot create " + dir_s + ": " + ec.message());
  if (fs::exists(dir / "store.sqlite"))
    return MakeError(ErrorCode::kConflict, dir_s + " already holds a store");
  std::string why;
  if (!site.tsdf.IsValid(&why))
    return MakeError(ErrorCode::kInvalidArgument, "TSDF settings: " + why);
  auto lock = TakeWriterLock(dir);
  if (!lock) return lock.error();
  auto fail = [&](Error e) {
    close(*lock);
    return e;
  };
  if (fs::exists(dir / "store.sqlite"))  // made by another process since the check above
    return fail(MakeError(ErrorCode::kConflict, dir_s + " already holds a store"));
  // Crash-safe creation: the database is made under a temporary name and renamed into
  // place once its schema is committed, so store.sqlite is either absent or whole. What
  // an interrupted creation left is removed; its site key (which signed nothing, as there
  // is no store) is kept if it is whole: it may already have been published.
  const fs::path key_path = dir / "site.key", tmp = dir / "store.sqlite.creating";
  for (const char* suffix : {"", "-journal", "-wal", "-shm"}) fs::remove(tmp.string() + suffix, ec);
  std::optional<SiteKey> old_key;
  if (fs::exists(key_path)) {
    std::ifstream in(key_path);
    auto k = SiteKey::FromPem(std::string((std::istreambuf_iterator<char>(in)), {}));
    if (k && k->has_private()) old_key = std::move(*k);
  }
  SiteKey key = old_key ? std::move(*old_key) : SiteKey::Generate();
  if (!old_key) {
    const int fd = ::open(key_path.c_str(), O_WRONLY | O_CREAT | O_TRUNC | O_CLOEXEC, 0600);
    const std::string pem = key.PrivatePem();
    if (fd < 0 || ::write(fd, pem.data(), pem.size()) != static_cast<ssize_t>(pem.size()) ||
        fsync(fd) != 0) {
      const int e = errno;
      if (fd >= 0) close(fd);
      return fail(MakeError(ErrorCode::kIo, "store " + dir_s + ": cannot write " +
                                                key_path.string() + ": " + std::strerror(e)));
    }
    close(fd);
  }
  const std::string pub = key.PublicPem();
  {
    sqlite3* db = nullptr;
    if (sqlite3_open_v2(tmp.c_str(), &db, SQLITE_OPEN_READWRITE | SQLITE_OPEN_CREATE, nullptr) !=
        SQLITE_OK) {
      Error e = SqlError(db, "store " + dir_s + ": cannot create " + tmp.string());
      sqlite3_close(db);
      return fail(e);
    }
    std::string sql = std::string("PRAGMA synchronous=FULL; BEGIN;") + kSchema +
                      sqlite_tiles::kSchema + sqlite_scans::kSchema;
    bool ok = sqlite3_exec(db, sql.c_str(), nullptr, nullptr, nullptr) == SQLITE_OK;
    {
      Stmt st(db, "INSERT INTO meta VALUES(?, ?)");
      for (const auto& [k, v] : std::vector<std::pair<std::string, std::string>>{
               {"schema_version", std::to_string(kSchemaVersion)},
               {"site", SiteJson(site).dump()},
               {"public_key", pub}}) {
        sqlite3_reset(st.s);
        sqlite3_bind_text(st.s, 1, k.c_str(), -1, SQLITE_TRANSIENT);
        sqlite3_bind_text(st.s, 2, v.c_str(), -1, SQLITE_TRANSIENT);
        ok = ok && sqlite3_step(st.s) == SQLITE_DONE;
      }
    }
    ok = ok && sqlite3_exec(db, "COMMIT", nullptr, nullptr, nullptr) == SQLITE_OK;
    Error e = ok ? Error{} : SqlError(db, "store " + dir_s + ": create schema");
    if (sqlite3_close(db) != SQLITE_OK && ok) {
      ok = false;
      e = MakeError(ErrorCode::kIo, "store " + dir_s + ": cannot close " + tmp.string());
    }
    if (!ok) return fail(e);
  }
  if (std::rename(tmp.c_str(), (dir / "store.sqlite").c_str()) != 0) {
    return fail(MakeError(ErrorCode::kIo, "store " + dir_s + ": cannot rename " + tmp.string() +
                                              ": " + std::strerror(errno)));
  }
  if (const int dfd = ::open(dir.c_str(), O_RDONLY | O_DIRECTORY | O_CLOEXEC); dfd >= 0) {
    fsync(dfd);  // the rename itself survives a power loss
    close(dfd);
  }
  auto db = OpenDb(dir / "store.sqlite", false);
  if (!db) return fail(db.error());
  return sqlite_store::Make(dir_s, *db, site, pub, std::move(key), *lock);
}

Result<std::unique_ptr<Store>> OpenSqliteStore(const std::string& dir_s, OpenMode mode) {
  const fs::path dir(dir_s);
  if (!fs::exists(dir / "store.sqlite"))
    return MakeError(ErrorCode::kNotFound, "no store in " + dir_s);
  int lock = -1;
  std::optional<SiteKey> key;
  if (mode == OpenMode::kWrite) {
    auto l = TakeWriterLock(dir);
    if (!l) return l.error();
    lock = *l;
    std::ifstream in(dir / "site.key");
    const std::string pem((std::istreambuf_iterator<char>(in)), {});
    auto k = SiteKey::FromPem(pem);
    if (!k || !k->has_private()) {
      close(lock);
      return MakeError(ErrorCode::kIo,
                       "cannot read the site's private key " + (dir / "site.key").string());
    }
    key = std::move(*k);
  }
  auto db = OpenDb(dir / "store.sqlite", mode == OpenMode::kRead);
  if (!db) {
    if (lock >= 0) close(lock);
    return MakeError(db.error().code, "store " + dir_s + ": " + db.error().message);
  }
  auto fail = [&](Error e) {
    sqlite3_close(*db);
    if (lock >= 0) close(lock);
    if (!e.message.starts_with("store ")) e.message = "store " + dir_s + ": " + e.message;
    return e;
  };
  if (mode == OpenMode::kWrite && sqlite3_db_readonly(*db, "main") == 1) {
    // SQLite silently opens a write-protected file read-only; say so now, not at the
    // first commit.
    return fail(MakeError(ErrorCode::kIo, "store " + dir_s + " is read-only for this process: " +
                                              (dir / "store.sqlite").string() +
                                              " cannot be opened for writing"));
  }
  auto schema = MetaValue(*db, "schema_version");
  if (!schema) return fail(schema.error());
  if (std::stoi(*schema) > kSchemaVersion) {
    return fail(MakeError(ErrorCode::kUnsupported, "store schema version " + *schema +
                                                       " is newer than this software's " +
                                                       std::to_string(kSchemaVersion)));
  }
  if (std::stoi(*schema) < kSchemaVersion && mode == OpenMode::kWrite) {
    // Migrations 1 -> 2, the tile rows' table (versions before it have no rows), and
    // 2 -> 3, the scan identities' (versions before it have none); both idempotent.
    const std::string sql = std::string("BEGIN;") + sqlite_tiles::kSchema + sqlite_scans::kSchema +
                            "UPDATE meta SET value = '" + std::to_string(kSchemaVersion) +
                            "' WHERE key = 'schema_version'; COMMIT;";
    if (sqlite3_exec(*db, sql.c_str(), nullptr, nullptr, nullptr) != SQLITE_OK) {
      Error e =
          SqlError(*db, "migrate the store to schema version " + std::to_string(kSchemaVersion));
      sqlite3_exec(*db, "ROLLBACK", nullptr, nullptr, nullptr);
      return fail(e);
    }
  } else if (std::stoi(*schema) < kSchemaVersion) {
    // A reader of an old store sees no tile rows or scans (the tables exist from here on).
    sqlite3_exec(*db, sqlite_tiles::kSchema, nullptr, nullptr, nullptr);
    sqlite3_exec(*db, sqlite_scans::kSchema, nullptr, nullptr, nullptr);
  }
  auto site = MetaValue(*db, "site");
  auto pub = MetaValue(*db, "public_key");
  if (!site) return fail(site.error());
  if (!pub) return fail(pub.error());
  SiteSettings settings;
  try {
    settings = SiteFromJson(json::parse(*site));
  } catch (const json::exception& e) {
    return fail(MakeError(ErrorCode::kCorrupt, std::string("store site config: ") + e.what()));
  }
  return sqlite_store::Make(dir_s, *db, settings, *pub, std::move(key), lock);
}

}  // namespace strata::mapping
