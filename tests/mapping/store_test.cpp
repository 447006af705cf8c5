// The store: versions reconstruct bit-identically, tampering is detected, one writer.
#include "strata/mapping/store.h"

#include <gtest/gtest.h>
#include <sqlite3.h>
#include <unistd.h>

#include <filesystem>

#include "strata/mapping/leaf_codec.h"
#include "strata/mapping/signing.h"
#include "strata/mapping/verify.h"

namespace strata::mapping {
namespace {

namespace fs = std::filesystem;

std::vector<Eigen::Vector3f> Fan(const Eigen::Vector3d& o, double floor_z, double half) {
  std::vector<Eigen::Vector3f> pts;
  for (double x = -half; x <= half; x += 0.1) {
    for (double y = -half; y <= half; y += 0.1)
      pts.emplace_back(o.x() + x, o.y() + y, floor_z + 0.1 * std::sin(x + y));
  }
  return pts;
}

/// Every leaf of a volume as records: the volume's full content, comparable bytewise.
std::vector<std::string> Snapshot(const TsdfVolume& v) { return EncodeLeaves(v, v.AllLeaves()); }

class StoreTest : public ::testing::Test {
 protected:
  void SetUp() override {
    dir_ = fs::temp_directory_path() /
           ("strata-store-" + std::to_string(getpid()) + "-" +
            ::testing::UnitTest::GetInstance()->current_test_info()->name());
    fs::remove_all(dir_);
    site_.name = "test";
    site_.origin_lat_deg = 40.7;
    site_.origin_lon_deg = -8.1;
    site_.checkpoint_every = 4;
  }
  void TearDown() override { fs::remove_all(dir_); }

  /// Commits `n` versions, each one survey leg further along x; returns the snapshots.
  std::vector<std::vector<std::string>> Fill(Store& store, int n) {
    TsdfVolume volume(site_.tsdf);
    std::vector<std::vector<std::string>> snaps;
    for (int i = 0; i < n; ++i) {
      const Eigen::Vector3d o(2.0 * i, 0, 5);
      const auto pts = Fan(o, i % 3 == 2 ? -1.5 : -1.0, 1.5);  // revisits with a change
      volume.IntegrateRays({{o, &pts, 1.0f}});
      VersionRecord v;
      v.commit_time_s = 1.7e9 + i;
      v.data_t0_s = 100.0 * i;
      v.data_t1_s = 100.0 * i + 99;
      v.vehicle = "sim-asv";
      v.log_name = "leg" + std::to_string(i) + ".slog";
      v.log_sha256 = std::string(64, 'a' + i);
      v.software = "strata test";
      v.parameters = "{}";
      v.calibration = "{}";
      v.pings = 1;
      v.points = pts.size();
      auto c = store.Commit(v, volume, volume.TakeChanges());
      EXPECT_TRUE(c.ok()) << c.error().message;
      EXPECT_EQ(c->id, i + 1);
      snaps.push_back(Snapshot(volume));
    }
    return snaps;
  }

  void Exec(const std::string& sql) {
    sqlite3* db = nullptr;
    ASSERT_EQ(sqlite3_open((dir_ / "store.sqlite").c_str(), &db), SQLITE_OK);
    char* err = nullptr;
    ASSERT_EQ(sqlite3_exec(db, sql.c_str(), nullptr, nullptr, &err), SQLITE_OK) << (err ? err : "");
    sqlite3_close(db);
  }

  fs::path dir_;
  SiteSettings site_;
};

TEST_F(StoreTest, EveryVersionReconstructsBitIdentically) {
  std::vector<std::vector<std::string>> snaps;
  {
    auto store = CreateSqliteStore(dir_.string(), site_);
    ASSERT_TRUE(store.ok()) << store.error().message;
    snaps = Fill(**store, 9);  // checkpoints at 4 and 8
  }
  auto store = OpenSqliteStore(dir_.string(), OpenMode::kRead);
  ASSERT_TRUE(store.ok()) << store.error().message;
  for (int v = 1; v <= 9; ++v) {
    TsdfVolume rebuilt((*store)->site().tsdf);
    ASSERT_TRUE((*store)->Reconstruct(v, rebuilt).ok());
    EXPECT_EQ(Snapshot(rebuilt), snaps[v - 1]) << "version " << v;
  }
  TsdfVolume none((*store)->site().tsdf);
  EXPECT_FALSE((*store)->Reconstruct(10, none).ok());
  auto key = SiteKey::FromPem((*store)->public_key_pem());
  ASSERT_TRUE(key.ok());
  const VerifyReport r = VerifyStore(**store, *key);
  EXPECT_TRUE(r.ok) << r.problem;
  EXPECT_EQ(r.versions, 9);
}

TEST_F(StoreTest, TamperingIsDetectedAtTheRightVersion) {
  {
    auto store = CreateSqliteStore(dir_.string(), site_);
    ASSERT_TRUE(store.ok());
    Fill(**store, 5);
  }
  auto verify = [&] {
    auto store = OpenSqliteStore(dir_.string(), OpenMode::kRead);
    EXPECT_TRUE(store.ok());
    auto key = SiteKey::FromPem((*store)->public_key_pem());
    return VerifyStore(**store, *key);
  };
  ASSERT_TRUE(verify().ok);
  // A metadata field.
  Exec("UPDATE versions SET vehicle = 'someone-else' WHERE id = 3");
  VerifyReport r = verify();
  EXPECT_FALSE(r.ok);
  EXPECT_EQ(r.first_bad, 3);
  Exec("UPDATE versions SET vehicle = 'sim-asv' WHERE id = 3");
  ASSERT_TRUE(verify().ok);
  // A delta row: swap in another version's leaf.
  Exec(
      "UPDATE deltas SET data = (SELECT data FROM deltas WHERE version = 1 LIMIT 1) WHERE rowid = "
      "(SELECT rowid FROM deltas WHERE version = 4 LIMIT 1)");
  r = verify();
  EXPECT_FALSE(r.ok);
  EXPECT_EQ(r.first_bad, 4);
  EXPECT_NE(r.problem.find("delta hash"), std::string::npos) << r.problem;
  // A signature (re-signing would need the private key).
  Exec("UPDATE versions SET signature = zeroblob(64) WHERE id = 2");
  r = verify();
  EXPECT_EQ(r.first_bad, 2);
  EXPECT_NE(r.problem.find("signature"), std::string::npos) << r.problem;
}

// A delta is read one record at a time; hashed in chunks it gives the stored hash; a
// missing row is named by verify; the hasher refuses to be used after it finished.
TEST_F(StoreTest, DeltasStreamThroughTheHash) {
  {
    auto store = CreateSqliteStore(dir_.string(), site_);
    ASSERT_TRUE(store.ok());
    Fill(**store, 3);
  }
  {
    auto store = OpenSqliteStore(dir_.string(), OpenMode::kRead);
    ASSERT_TRUE(store.ok());
    auto versions = (*store)->Versions();
    ASSERT_TRUE(versions.ok());
    ASSERT_EQ(versions->size(), 3u);
    for (const auto& v : *versions) {
      std::vector<std::string> records;
      auto r = (*store)->ForEachDeltaRecord(v.id, [&](const std::string& rec) -> Result<void> {
        records.push_back(rec);
        return {};
      });
      ASSERT_TRUE(r.ok()) << r.error().message;
      ASSERT_EQ(records.size(), v.leaves);
      ASSERT_GT(records.size(), 1u);
      EXPECT_EQ(DeltaHash(records), v.delta_hash);
      DeltaHasher h;
      h.Add(std::vector<std::string>(records.begin(), records.begin() + 1));
      for (size_t i = 1; i < records.size(); ++i) h.Add(records[i]);
      EXPECT_EQ(h.Finish(), v.delta_hash);
      EXPECT_THROW(h.Finish(), std::logic_error);
      EXPECT_THROW(h.Add(records[0]), std::logic_error);
    }
    // The callback's error stops the walk and is returned.
    int seen = 0;
    auto stopped = (*store)->ForEachDeltaRecord(1, [&](const std::string&) -> Result<void> {
      ++seen;
      return MakeError(ErrorCode::kIo, "stop here");
    });
    EXPECT_FALSE(stopped.ok());
    EXPECT_EQ(seen, 1);
  }
  Exec("DELETE FROM deltas WHERE rowid = (SELECT rowid FROM deltas WHERE version = 2 LIMIT 1)");
  auto store = OpenSqliteStore(dir_.string(), OpenMode::kRead);
  ASSERT_TRUE(store.ok());
  auto key = SiteKey::FromPem((*store)->public_key_pem());
  const VerifyReport r = VerifyStore(**store, *key);
  EXPECT_FALSE(r.ok);
  EXPECT_EQ(r.first_bad, 2);
  EXPECT_NE(r.problem.find("leaves, metadata says"), std::string::npos) << r.problem;
}

TEST_F(StoreTest, ASecondWriterIsRefused) {
  auto first = CreateSqliteStore(dir_.string(), site_);
  ASSERT_TRUE(first.ok());
  auto second = OpenSqliteStore(dir_.string(), OpenMode::kWrite);
  ASSERT_FALSE(second.ok());
  EXPECT_EQ(second.error().code, ErrorCode::kConflict);
  EXPECT_NE(second.error().message.find("another process"), std::string::npos);
  auto reader = OpenSqliteStore(dir_.string(), OpenMode::kRead);  // readers are fine
  EXPECT_TRUE(reader.ok());
  first->reset();
  EXPECT_TRUE(OpenSqliteStore(dir_.string(), OpenMode::kWrite).ok());
  EXPECT_EQ(CreateSqliteStore(dir_.string(), site_).error().code, ErrorCode::kConflict);
  EXPECT_EQ(OpenSqliteStore((dir_ / "nothing").string(), OpenMode::kRead).error().code,
            ErrorCode::kNotFound);
}

}  // namespace
}  // namespace strata::mapping
