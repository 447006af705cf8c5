// The signed head: what verification alone cannot see, a rollback or a rewritten history
// (issue 36, case 13), seen by an auditor who kept a head.
#include "strata/mapping/head.h"

#include <gtest/gtest.h>
#include <unistd.h>

#include <filesystem>

#include "strata/mapping/verify.h"

namespace strata::mapping {
namespace {

namespace fs = std::filesystem;

class HeadTest : public ::testing::Test {
 protected:
  void SetUp() override {
    dir_ = fs::temp_directory_path() / ("strata-head-" + std::to_string(::getpid()));
    fs::remove_all(dir_);
    fs::create_directories(dir_);
  }
  void TearDown() override { fs::remove_all(dir_); }

  /// Commits a version of one DEM row whose bytes are `tag`.
  static void Commit(Store& store, const std::string& tag) {
    const TsdfVolume volume(store.site().tsdf);
    std::vector<TileRow> rows = {{"dem", {21, 1000, 700}, 0, {}, tag}};
    VersionRecord meta;
    meta.vehicle = "asv";
    meta.log_sha256 = std::string(64, 'a');
    meta.parameters = "{}";
    ASSERT_TRUE(store.Commit(meta, volume, ChangeSet{}, std::move(rows)).ok());
  }
  fs::path dir_;
};

TEST_F(HeadTest, AKeptHeadSeesARollbackAndARewriteThatVerificationDoesNot) {
  SiteSettings site;
  site.name = "head-test";
  site.origin_lat_deg = 40.7;
  site.origin_lon_deg = -8.1;
  const std::string a = (dir_ / "a").string(), backup = (dir_ / "backup").string();
  {
    auto store = CreateSqliteStore(a, site);
    ASSERT_TRUE(store.ok()) << store.error().message;
    Commit(**store, "one");
    Commit(**store, "two");
  }
  fs::copy(a, backup, fs::copy_options::recursive);  // the store as of version 2
  Head head;
  std::string pem;
  {
    auto store = OpenSqliteStore(a, OpenMode::kWrite);
    ASSERT_TRUE(store.ok()) << store.error().message;
    Commit(**store, "three");
    auto versions = (*store)->Versions();
    ASSERT_TRUE(versions.ok());
    head = HeadOf(versions->back(), site.name);
    pem = (*store)->public_key_pem();
  }
  const auto key = SiteKey::FromPem(pem);
  ASSERT_TRUE(key.ok());
  // The auditor keeps the head as JSON; it reads back the same.
  auto kept = ParseHead(HeadJson(head));
  ASSERT_TRUE(kept.ok()) << kept.error().message;
  EXPECT_EQ(kept->version, 3);
  EXPECT_EQ(kept->hash, head.hash);
  EXPECT_EQ(kept->site, "head-test");
  {
    auto store = OpenSqliteStore(a, OpenMode::kRead);
    ASSERT_TRUE(store.ok());
    EXPECT_TRUE(CheckHead(**store, *key, *kept).ok());
  }
  // The store put back to its state at version 2 (a restored backup, or the newest
  // version's rows deleted): its chain verifies, and the head says it went back.
  {
    auto store = OpenSqliteStore(backup, OpenMode::kRead);
    ASSERT_TRUE(store.ok());
    EXPECT_TRUE(VerifyStore(**store, *key).ok);
    const auto r = CheckHead(**store, *key, *kept);
    ASSERT_FALSE(r.ok());
    EXPECT_EQ(r.error().code, ErrorCode::kCorrupt);
    EXPECT_NE(r.error().message.find("rolled back"), std::string::npos) << r.error().message;
    EXPECT_NE(r.error().message.find("latest version is 2"), std::string::npos);
  }
  // Another version 3 on top of it, signed with the same key: a rewritten history.
  {
    auto store = OpenSqliteStore(backup, OpenMode::kWrite);
    ASSERT_TRUE(store.ok());
    Commit(**store, "three, otherwise");
    EXPECT_TRUE(VerifyStore(**store, *key).ok);
    const auto r = CheckHead(**store, *key, *kept);
    ASSERT_FALSE(r.ok());
    EXPECT_NE(r.error().message.find("rewritten"), std::string::npos) << r.error().message;
  }
}

TEST_F(HeadTest, AForgedOrDamagedHeadIsRefusedNamingTheField) {
  Head h;
  h.version = 3;
  h.hash.fill(7);
  h.signature = std::string(64, 's');
  auto other = SiteKey::Generate();
  auto store = CreateSqliteStore((dir_ / "s").string(), SiteSettings{});
  ASSERT_TRUE(store.ok());
  const auto r = CheckHead(**store, other, h);
  ASSERT_FALSE(r.ok());
  EXPECT_NE(r.error().message.find("not a head of this site"), std::string::npos);
  EXPECT_NE(ParseHead("[]").error().message.find("not a JSON object"), std::string::npos);
  std::string j = HeadJson(h);
  EXPECT_TRUE(ParseHead(j).ok());
  j.replace(j.find("\"version\":3"), 11, "\"version\":0");
  EXPECT_NE(ParseHead(j).error().message.find("\"version\""), std::string::npos);
  std::string k = HeadJson(h);
  k.replace(k.find("0707"), 4, "zz07");
  EXPECT_NE(ParseHead(k).error().message.find("\"hash\""), std::string::npos);
}

}  // namespace
}  // namespace strata::mapping
