#include <sqlite3.h>
#include <unistd.h>
#include <zlib.h>

#include <algorithm>
#include <cstdio>
#include <cstring>
#include <filesystem>
#include <optional>

#include <tbb/parallel_for.h>

#include "sqlite_scans.h"
#include "sqlite_store_impl.h"
#include "sqlite_tiles.h"
#include "sqlite_util.h"
#include "strata/mapping/leaf_codec.h"
#include "strata/mapping/signing.h"
#include "strata/mapping/store.h"

namespace strata::mapping {
namespace {

class SqliteStore final : public Store {
 public:
  SqliteStore(std::string dir, sqlite3* db, SiteSettings site, std::string public_pem,
              std::optional<SiteKey> key, int lock_fd)
      : dir_(std::move(dir)),
        db_(db),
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

  Result<std::vector<StoredScan>> ScanKeys(double t0_s, double t1_s) const override {
    return sqlite_scans::KeysBetween(db_, t0_s, t1_s);
  }

  Result<VersionRecord> Commit(VersionRecord v, const TsdfVolume& volume, const ChangeSet& changes,
                               std::vector<TileRow> tiles,
                               const std::vector<ScanId>& scans) override {
    if (!key_) return MakeError(ErrorCode::kConflict, "store " + dir_ + " opened read-only");
    auto last = Latest();
    if (!last) return InStore(last.error(), "cannot read its latest version");
    Digest parent_hash{};
    v.id = last->empty() ? 1 : last->back().id + 1;
    v.parent = last->empty() ? 0 : last->back().id;
    if (!last->empty()) parent_hash = last->back().hash;

    // Errors name the store and the version: "store DIR: cannot commit version N: ...".
    const std::string doing = "cannot commit version " + std::to_string(v.id);
    if (sqlite3_exec(db_, "BEGIN IMMEDIATE", nullptr, nullptr, nullptr) != SQLITE_OK)
      return InStore(SqlError(db_, "begin"), doing);
    auto fail_with = [&](const Error& e) {
      const int rc = sqlite3_errcode(db_);  // before the rollback resets it
      sqlite3_exec(db_, "ROLLBACK", nullptr, nullptr, nullptr);
      return InStore(e, doing, rc);
    };
    auto fail = [&](const std::string& what) { return fail_with(SqlError(db_, what)); };
    // The delta's rows go in first, hashed as they are written: the version's row needs
    // the hash, and the transaction makes the order invisible.
    DeltaHasher delta;
    if (auto r = InsertLeafChunks("deltas", v.id, volume, changes.leaves, &delta); !r)
      return fail_with(r.error());
    v.leaves = changes.leaves.size();
    v.delta_hash = delta.Finish();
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
    if (!sig) return fail_with(sig.error());
    v.signature = *sig;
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
    if (auto r = sqlite_tiles::Insert(db_, v.id, tiles); !r) return fail_with(r.error());
    if (auto r = sqlite_scans::Insert(db_, v.id, scans); !r) return fail_with(r.error());
    if (site_.checkpoint_every > 0 && v.id % site_.checkpoint_every == 0) {
      if (auto r = InsertLeafChunks("checkpoints", v.id, volume, volume.AllLeaves(), nullptr); !r)
        return fail_with(r.error());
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

  Result<void> ForEachDeltaRecord(
      int64_t version, const std::function<Result<void>(const std::string&)>& f) const override {
    return ForEachRecord("SELECT data FROM deltas WHERE version = ? ORDER BY x, y, z", version,
                         [&](std::string record) { return f(record); });
  }

 private:
  /// "store DIR: DOING: MESSAGE", and for a failed write what the cause was.
  Error InStore(const Error& e, const std::string& doing, int rc = -1) const {
    std::string m = "store " + dir_ + ": " + doing + ": " + e.message;
    if (rc < 0) rc = sqlite3_errcode(db_);
    if (rc == SQLITE_FULL || (rc & 0xff) == SQLITE_IOERR) {
      m += " (" + sqlite_store::WriteFailureCause(dir_) + ")";
    } else if ((rc & 0xff) == SQLITE_READONLY) {
      m += " (the store is read-only for this process)";
    }
    return MakeError(e.code, m);
  }

  /// The newest version (empty if none): one row, not the whole table.
  Result<std::vector<VersionRecord>> Latest() const {
    return Query("SELECT * FROM versions ORDER BY id DESC LIMIT 1", "");
  }

  /// Inserts the records of `leaves` (sorted) into `table`, 2,048 (8.5 MB) at a time,
  /// adding them to `hasher` if given. Whole, a 300 s version's delta of `bejanca` is
  /// ~240 MB of records and a checkpoint ~700 MB, beside the volume itself.
  Result<void> InsertLeafChunks(const char* table, int64_t version, const TsdfVolume& volume,
                                const std::vector<openvdb::Coord>& leaves, DeltaHasher* hasher) {
    constexpr size_t kChunk = 2048;
    for (size_t i = 0; i < leaves.size(); i += kChunk) {
      const std::vector<openvdb::Coord> chunk(
          leaves.begin() + static_cast<std::ptrdiff_t>(i),
          leaves.begin() + static_cast<std::ptrdiff_t>(std::min(leaves.size(), i + kChunk)));
      const std::vector<std::string> records = EncodeLeaves(volume, chunk);
      if (hasher) hasher->Add(records);
      if (auto r = InsertLeaves(table, version, records); !r) return r;
    }
    return {};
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
    int rc;
    while ((rc = sqlite3_step(st.s)) == SQLITE_ROW) {
      auto raw =
          UnpackRecord(sqlite3_column_blob(st.s, 0), sqlite3_column_bytes(st.s, 0), Background());
      if (!raw) {
        return MakeError(ErrorCode::kCorrupt,
                         "version " + std::to_string(version) + ": " + raw.error().message);
      }
      if (auto r = f(std::move(*raw)); !r) return r;
    }
    // A read that fails part way (a damaged page) is an error, not the end of the rows.
    if (rc != SQLITE_DONE) return SqlError(db_, "version " + std::to_string(version) + ": leaves");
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
    int rc;
    while ((rc = sqlite3_step(st.s)) == SQLITE_ROW) {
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
    // Stopping at a failed step would pass off the versions before it as all of them.
    if (rc != SQLITE_DONE) return SqlError(db_, "query versions");
    return out;
  }

  std::string dir_;
  sqlite3* db_;
  SiteSettings site_;
  std::string public_pem_;
  std::optional<SiteKey> key_;
  int lock_fd_;
};

}  // namespace

std::unique_ptr<Store> sqlite_store::Make(std::string dir, sqlite3* db, SiteSettings site,
                                          std::string public_pem, std::optional<SiteKey> key,
                                          int lock_fd) {
  return std::make_unique<SqliteStore>(std::move(dir), db, std::move(site), std::move(public_pem),
                                       std::move(key), lock_fd);
}

}  // namespace strata::mapping
