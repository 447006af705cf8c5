#include <fcntl.h>
#include <sqlite3.h>
#include <sys/file.h>
#include <sys/stat.h>
#include <unistd.h>
#include <zlib.h>

#include <algorithm>
#include <cerrno>
#include <chrono>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <nlohmann/json.hpp>

#include <tbb/parallel_for.h>

#include "sqlite_tiles.h"
#include "sqlite_util.h"
#include "strata/mapping/leaf_codec.h"
#include "strata/mapping/signing.h"
#include "strata/mapping/store.h"

namespace strata::mapping {
namespace {

namespace fs = std::filesystem;
using nlohmann::json;

/// 1: versions, deltas, checkpoints. 2: tile rows (sqlite_tiles.h), added on open.
constexpr int kSchemaVersion = 2;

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

class SqliteStore final : public Store {
 public:
  SqliteStore(sqlite3* db, SiteSettings site, std::string public_pem, std::optional<SiteKey> key,
              int lock_fd)
      : db_(db),
        site_(std::move(site)),
        public_pem_(std::move(public_pem)),
        key_(std::move(key)),
        lock_fd_(lock_fd) {}
  ~SqliteStore() override {
    sqlite3_close(db_);
    if (lock_fd_ >= 0) close(lock_fd_);  // releases the flock
  }

  const SiteSettings& site() const override { return site_; }
  float Background() const { return static_cast<float>(site_.tsdf.truncation_m); }
  std::string public_key_pem() const override { return public_pem_; }

  Result<std::vector<VersionRecord>> Versions() const override {
    return Query("SELECT * FROM versions ORDER BY id", "");
  }
  Result<std::vector<VersionRecord>> VersionsOfLog(const std::string& sha) const override {
    return Query("SELECT * FROM versions WHERE log_sha256 = ? ORDER BY id", sha);
  }

  Result<int64_t> LatestId() const override {
    Stmt st(db_, "SELECT max(id) FROM versions");
    if (!st || sqlite3_step(st.s) != SQLITE_ROW) return SqlError(db_, "latest version");
    return sqlite3_column_type(st.s, 0) == SQLITE_NULL ? int64_t{0} : sqlite3_column_int64(st.s, 0);
  }

  Result<std::optional<TileRow>> Tile(const std::string& layer, const TileId& id,
                                      int64_t version) const override {
    return sqlite_tiles::Get(db_, layer, id, version);
  }
  Result<std::vector<RowInfo>> TilesOfVersion(int64_t version, bool with_data) const override {
    return sqlite_tiles::OfVersion(db_, version, with_data);
  }
  Result<std::optional<TileRange>> TileExtent(const std::string& layer, int z) const override {
    return sqlite_tiles::Extent(db_, layer, z);
  }

  Result<VersionRecord> Commit(VersionRecord v, const TsdfVolume& volume, const ChangeSet& changes,
                               std::vector<TileRow> tiles) override {
    if (!key_) return MakeError(ErrorCode::kConflict, "store opened read-only");
    auto last = Latest();
    if (!last) return last.error();
    Digest parent_hash{};
    v.id = last->empty() ? 1 : last->back().id + 1;
    v.parent = last->empty() ? 0 : last->back().id;
    if (!last->empty()) parent_hash = last->back().hash;
    const std::vector<std::string> records = EncodeLeaves(volume, changes.leaves);
    v.leaves = records.size();
    v.delta_hash = DeltaHash(records);
    for (auto& t : tiles) {
      t.version = v.id;
      t.hash = Sha256(t.data.data(), t.data.size());
    }
    v.tiles_hash = TilesHash(tiles);
    if (!changes.bbox.empty()) {
      const auto& b = changes.bbox;
      v.bbox = {b.min().x(), b.min().y(), b.min().z(), b.max().x(), b.max().y(), b.max().z()};
    }
    v.hash = ComputeVersionHash(parent_hash, v);
    auto sig = key_->Sign(std::string(v.hash.begin(), v.hash.end()));
    if (!sig) return sig.error();
    v.signature = *sig;

    if (sqlite3_exec(db_, "BEGIN IMMEDIATE", nullptr, nullptr, nullptr) != SQLITE_OK)
      return SqlError(db_, "begin");
    auto fail = [&](const std::string& what) {
      Error e = SqlError(db_, what);
      sqlite3_exec(db_, "ROLLBACK", nullptr, nullptr, nullptr);
      return e;
    };
    {
      Stmt st(db_, "INSERT INTO versions VALUES(?,?,?,?,?,?,?,?,?,?,?,?,?,?,?,?,?,?,?,?)");
      if (!st) return fail("prepare version insert");
      int i = 1;
      sqlite3_bind_int64(st.s, i++, v.id);
      sqlite3_bind_int64(st.s, i++, v.parent);
      sqlite3_bind_double(st.s, i++, v.commit_time_s);
      sqlite3_bind_double(st.s, i++, v.data_t0_s);
      sqlite3_bind_double(st.s, i++, v.data_t1_s);
      for (const std::string* t :
           {&v.vehicle, &v.log_name, &v.log_sha256, &v.software, &v.parameters, &v.calibration}) {
        sqlite3_bind_text(st.s, i++, t->c_str(), -1, SQLITE_TRANSIENT);
      }
      sqlite3_bind_int64(st.s, i++, static_cast<int64_t>(v.pings));
      sqlite3_bind_int64(st.s, i++, static_cast<int64_t>(v.points));
      sqlite3_bind_int64(st.s, i++, static_cast<int64_t>(v.rejected));
      std::string bbox;
      for (int k = 0; k < 6; ++k) bbox += (k ? " " : "") + std::to_string(v.bbox[k]);
      sqlite3_bind_text(st.s, i++, bbox.c_str(), -1, SQLITE_TRANSIENT);
      sqlite3_bind_int64(st.s, i++, static_cast<int64_t>(v.leaves));
      const std::string dh = ToHex(v.delta_hash), th = ToHex(v.tiles_hash), h = ToHex(v.hash);
      sqlite3_bind_text(st.s, i++, dh.c_str(), -1, SQLITE_TRANSIENT);
      sqlite3_bind_text(st.s, i++, th.c_str(), -1, SQLITE_TRANSIENT);
      sqlite3_bind_text(st.s, i++, h.c_str(), -1, SQLITE_TRANSIENT);
      sqlite3_bind_blob(st.s, i++, v.signature.data(), static_cast<int>(v.signature.size()),
                        SQLITE_TRANSIENT);
      if (sqlite3_step(st.s) != SQLITE_DONE) return fail("insert version " + std::to_string(v.id));
    }
    if (auto r = InsertLeaves("deltas", v.id, records); !r) return fail(r.error().message);
    if (auto r = sqlite_tiles::Insert(db_, v.id, tiles); !r) return fail(r.error().message);
    if (site_.checkpoint_every > 0 && v.id % site_.checkpoint_every == 0) {
      // In chunks: a whole bejanca checkpoint as records would be ~700 MB at once.
      const std::vector<openvdb::Coord> all = volume.AllLeaves();
      for (size_t i = 0; i < all.size(); i += 8192) {
        const std::vector<openvdb::Coord> chunk(
            all.begin() + static_cast<std::ptrdiff_t>(i),
            all.begin() + static_cast<std::ptrdiff_t>(std::min(all.size(), i + 8192)));
        if (auto r = InsertLeaves("checkpoints", v.id, EncodeLeaves(volume, chunk)); !r)
          return fail(r.error().message);
      }
    }
    if (sqlite3_exec(db_, "COMMIT", nullptr, nullptr, nullptr) != SQLITE_OK) return fail("commit");
    return v;
  }

  Result<void> Reconstruct(int64_t version, TsdfVolume& out) const override {
    if (version == 0) return {};
    auto last = Latest();
    if (!last) return last.error();
    if (version < 0 || version > (last->empty() ? 0 : last->back().id)) {
      return MakeError(ErrorCode::kNotFound, "no version " + std::to_string(version));
    }
    int64_t start = 0;
    {
      Stmt st(db_, "SELECT max(version) FROM checkpoints WHERE version <= ?");
      sqlite3_bind_int64(st.s, 1, version);
      if (sqlite3_step(st.s) == SQLITE_ROW && sqlite3_column_type(st.s, 0) != SQLITE_NULL) {
        start = sqlite3_column_int64(st.s, 0);
      }
    }
    // Newest first: a leaf's newest record (a delta, else the checkpoint's) is its state
    // at `version`; older records of it are skipped before they are decompressed.
    // Decompression runs in parallel; leaves are set serially (a topology change).
    std::vector<uint64_t> done;
    for (int64_t v = version; v > start; --v) {
      if (auto r = ApplyNewest("SELECT x, y, z, data FROM deltas WHERE version = ?", v, done, out);
          !r)
        return r;
    }
    if (start > 0) {
      if (auto r = ApplyNewest("SELECT x, y, z, data FROM checkpoints WHERE version = ?", start,
                               done, out);
          !r)
        return r;
    }
    return {};
  }

  Result<std::vector<std::string>> DeltaRecords(int64_t version) const override {
    std::vector<std::string> out;
    auto r = ForEachRecord("SELECT data FROM deltas WHERE version = ? ORDER BY x, y, z", version,
                           [&](std::string record) -> Result<void> {
                             out.push_back(std::move(record));
                             return {};
                           });
    if (!r) return r.error();
    return out;
  }

 private:
  /// The newest version (empty if none): one row, not the whole table.
  Result<std::vector<VersionRecord>> Latest() const {
    return Query("SELECT * FROM versions ORDER BY id DESC LIMIT 1", "");
  }

  Result<void> InsertLeaves(const char* table, int64_t version,
                            const std::vector<std::string>& records) {
    const std::string sql = std::string("INSERT INTO ") + table + " VALUES(?,?,?,?,?)";
    Stmt st(db_, sql.c_str());
    if (!st) return SqlError(db_, "prepare leaf insert");
    // Deflate is most of a commit's CPU: pack in parallel, insert in order.
    std::vector<std::string> packed(records.size());
    tbb::parallel_for(size_t{0}, records.size(),
                      [&](size_t i) { packed[i] = PackRecord(records[i]); });
    for (size_t i = 0; i < records.size(); ++i) {
      const openvdb::Coord o = RecordOrigin(records[i]);
      const std::string& z = packed[i];
      sqlite3_reset(st.s);
      sqlite3_bind_int64(st.s, 1, version);
      sqlite3_bind_int(st.s, 2, o.x());
      sqlite3_bind_int(st.s, 3, o.y());
      sqlite3_bind_int(st.s, 4, o.z());
      sqlite3_bind_blob(st.s, 5, z.data(), static_cast<int>(z.size()), SQLITE_TRANSIENT);
      if (sqlite3_step(st.s) != SQLITE_DONE)
        return SqlError(db_, std::string("insert into ") + table);
    }
    return {};
  }

  /// Calls `f` with every leaf record `sql` (bound to `version`) selects, unpacked.
  template <class F>
  Result<void> ForEachRecord(const char* sql, int64_t version, F&& f) const {
    Stmt st(db_, sql);
    if (!st) return SqlError(db_, "prepare leaf query");
    sqlite3_bind_int64(st.s, 1, version);
    while (sqlite3_step(st.s) == SQLITE_ROW) {
      auto raw =
          UnpackRecord(sqlite3_column_blob(st.s, 0), sqlite3_column_bytes(st.s, 0), Background());
      if (!raw) {
        return MakeError(ErrorCode::kCorrupt,
                         "version " + std::to_string(version) + ": " + raw.error().message);
      }
      if (auto r = f(std::move(*raw)); !r) return r;
    }
    return {};
  }

  /// Applies the rows of `version` whose leaf is not in `done` (sorted keys; they are
  /// added), in batches: blobs copied into one buffer, decompressed in parallel, applied
  /// in order.
  Result<void> ApplyNewest(const char* sql, int64_t version, std::vector<uint64_t>& done,
                           TsdfVolume& out) const {
    Stmt st(db_, sql);
    if (!st) return SqlError(db_, "prepare leaf query");
    sqlite3_bind_int64(st.s, 1, version);
    std::vector<char> buffer;
    std::vector<std::pair<size_t, size_t>> blobs;  // offset, size in buffer
    std::vector<LeafData> leaves;
    std::vector<uint64_t> fresh;
    auto flush = [&]() -> Result<void> {
      leaves.resize(blobs.size());
      std::vector<Error> errors(blobs.size());
      std::vector<char> bad(blobs.size(), 0);
      tbb::parallel_for(size_t{0}, blobs.size(), [&](size_t i) {
        auto r =
            UnpackLeaf(buffer.data() + blobs[i].first, blobs[i].second, Background(), leaves[i]);
        if (!r) bad[i] = 1, errors[i] = r.error();
      });
      for (size_t i = 0; i < blobs.size(); ++i) {
        if (bad[i])
          return MakeError(ErrorCode::kCorrupt,
                           "version " + std::to_string(version) + ": " + errors[i].message);
        out.SetLeaf(leaves[i].origin, leaves[i].active, leaves[i].sdf, leaves[i].weight);
      }
      blobs.clear();
      buffer.clear();
      return {};
    };
    const auto part = [](int v) {
      return static_cast<uint64_t>((int64_t{v} >> 3) + (int64_t{1} << 20)) & 0x1FFFFF;
    };
    int rc;
    while ((rc = sqlite3_step(st.s)) == SQLITE_ROW) {
      const uint64_t k = part(sqlite3_column_int(st.s, 0)) << 42 |
                         part(sqlite3_column_int(st.s, 1)) << 21 |
                         part(sqlite3_column_int(st.s, 2));
      if (std::binary_search(done.begin(), done.end(), k)) continue;
      fresh.push_back(k);
      const auto* p = static_cast<const char*>(sqlite3_column_blob(st.s, 3));
      const size_t n = static_cast<size_t>(sqlite3_column_bytes(st.s, 3));
      blobs.emplace_back(buffer.size(), n);
      buffer.insert(buffer.end(), p, p + n);
      if (blobs.size() == 8192) {
        if (auto r = flush(); !r) return r;
      }
    }
    if (rc != SQLITE_DONE)
      return SqlError(db_, "read leaves of version " + std::to_string(version));
    if (auto r = flush(); !r) return r;
    std::sort(fresh.begin(), fresh.end());
    const size_t mid = done.size();
    done.insert(done.end(), fresh.begin(), fresh.end());
    std::inplace_merge(done.begin(), done.begin() + static_cast<std::ptrdiff_t>(mid), done.end());
    return {};
  }

  Result<std::vector<VersionRecord>> Query(const char* sql, const std::string& arg) const {
    Stmt st(db_, sql);
    if (!st) return SqlError(db_, "query versions");
    if (!arg.empty()) sqlite3_bind_text(st.s, 1, arg.c_str(), -1, SQLITE_TRANSIENT);
    std::vector<VersionRecord> out;
    auto text = [&](int c) {
      const auto* p = sqlite3_column_text(st.s, c);
      return p ? std::string(reinterpret_cast<const char*>(p)) : std::string();
    };
    while (sqlite3_step(st.s) == SQLITE_ROW) {
      VersionRecord v;
      v.id = sqlite3_column_int64(st.s, 0);
      v.parent = sqlite3_column_int64(st.s, 1);
      v.commit_time_s = sqlite3_column_double(st.s, 2);
      v.data_t0_s = sqlite3_column_double(st.s, 3);
      v.data_t1_s = sqlite3_column_double(st.s, 4);
      v.vehicle = text(5), v.log_name = text(6), v.log_sha256 = text(7);
      v.software = text(8), v.parameters = text(9), v.calibration = text(10);
      v.pings = sqlite3_column_int64(st.s, 11);
      v.points = sqlite3_column_int64(st.s, 12);
      v.rejected = sqlite3_column_int64(st.s, 13);
      std::sscanf(text(14).c_str(), "%d %d %d %d %d %d", &v.bbox[0], &v.bbox[1], &v.bbox[2],
                  &v.bbox[3], &v.bbox[4], &v.bbox[5]);
      v.leaves = sqlite3_column_int64(st.s, 15);
      const bool ok = FromHex(text(16), v.delta_hash) && FromHex(text(17), v.tiles_hash) &&
                      FromHex(text(18), v.hash);
      if (!ok)
        return MakeError(ErrorCode::kCorrupt,
                         "version " + std::to_string(v.id) + ": malformed hash column");
      v.signature.assign(static_cast<const char*>(sqlite3_column_blob(st.s, 19)),
                         sqlite3_column_bytes(st.s, 19));
      out.push_back(std::move(v));
    }
    return out;
  }

  sqlite3* db_;
  SiteSettings site_;
  std::string public_pem_;
  std::optional<SiteKey> key_;
  int lock_fd_;
};

Result<sqlite3*> OpenDb(const fs::path& path, bool create) {
  sqlite3* db = nullptr;
  const int flags = create ? SQLITE_OPEN_READWRITE | SQLITE_OPEN_CREATE : SQLITE_OPEN_READWRITE;
  if (sqlite3_open_v2(path.c_str(), &db, flags, nullptr) != SQLITE_OK) {
    Error e = SqlError(db, "open " + path.string());
    sqlite3_close(db);
    return e;
  }
  sqlite3_busy_timeout(db, 5000);
  // WAL: readers never block the writer; FULL sync: a committed version survives power loss.
  sqlite3_exec(db, "PRAGMA journal_mode=WAL; PRAGMA synchronous=FULL; PRAGMA foreign_keys=ON;",
               nullptr, nullptr, nullptr);
  return db;
}

Result<int> TakeWriterLock(const fs::path& dir) {
  const fs::path lock = dir / "writer.lock";
  const int fd = ::open(lock.c_str(), O_RDWR | O_CREAT | O_CLOEXEC, 0644);
  if (fd < 0)
    return MakeError(ErrorCode::kIo, "cannot open " + lock.string() + ": " + std::strerror(errno));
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
  SiteKey key = SiteKey::Generate();
  {
    const fs::path key_path = dir / "site.key";
    const int fd = ::open(key_path.c_str(), O_WRONLY | O_CREAT | O_EXCL | O_CLOEXEC, 0600);
    const std::string pem = key.PrivatePem();
    if (fd < 0 || ::write(fd, pem.data(), pem.size()) != static_cast<ssize_t>(pem.size()) ||
        fsync(fd) != 0) {
      if (fd >= 0) close(fd);
      close(*lock);
      return MakeError(ErrorCode::kIo,
                       "cannot write " + key_path.string() + ": " + std::strerror(errno));
    }
    close(fd);
  }
  auto db = OpenDb(dir / "store.sqlite", true);
  if (!db) {
    close(*lock);
    return db.error();
  }
  const std::string pub = key.PublicPem();
  std::string sql = std::string("BEGIN;") + kSchema + sqlite_tiles::kSchema;
  char* err = nullptr;
  bool ok = sqlite3_exec(*db, sql.c_str(), nullptr, nullptr, &err) == SQLITE_OK;
  {
    Stmt st(*db, "INSERT INTO meta VALUES(?, ?)");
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
  ok = ok && sqlite3_exec(*db, "COMMIT", nullptr, nullptr, &err) == SQLITE_OK;
  if (!ok) {
    Error e = SqlError(*db, "create schema");
    sqlite3_free(err);
    sqlite3_close(*db);
    close(*lock);
    return e;
  }
  return std::unique_ptr<Store>(new SqliteStore(*db, site, pub, std::move(key), *lock));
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
  auto db = OpenDb(dir / "store.sqlite", false);
  if (!db) {
    if (lock >= 0) close(lock);
    return db.error();
  }
  auto fail = [&](Error e) {
    sqlite3_close(*db);
    if (lock >= 0) close(lock);
    return e;
  };
  auto schema = MetaValue(*db, "schema_version");
  if (!schema) return fail(schema.error());
  if (std::stoi(*schema) > kSchemaVersion) {
    return fail(MakeError(ErrorCode::kUnsupported, "store schema version " + *schema +
                                                       " is newer than this software's " +
                                                       std::to_string(kSchemaVersion)));
  }
  if (std::stoi(*schema) < kSchemaVersion && mode == OpenMode::kWrite) {
    // Migration 1 -> 2: the tile rows' table; versions before it have no rows.
    const std::string sql = std::string("BEGIN;") + sqlite_tiles::kSchema +
                            "UPDATE meta SET value = '" + std::to_string(kSchemaVersion) +
                            "' WHERE key = 'schema_version'; COMMIT;";
    if (sqlite3_exec(*db, sql.c_str(), nullptr, nullptr, nullptr) != SQLITE_OK) {
      Error e = SqlError(*db, "migrate the store to schema version 2");
      sqlite3_exec(*db, "ROLLBACK", nullptr, nullptr, nullptr);
      return fail(e);
    }
  } else if (std::stoi(*schema) < kSchemaVersion) {
    // A reader of an old store sees no tile rows (the table exists from here on).
    sqlite3_exec(*db, sqlite_tiles::kSchema, nullptr, nullptr, nullptr);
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
  return std::unique_ptr<Store>(new SqliteStore(*db, settings, *pub, std::move(key), lock));
}

}  // namespace strata::mapping
