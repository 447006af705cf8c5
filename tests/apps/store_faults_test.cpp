// A full disk and a read-only store under `strata ingest`: a clear error naming the store
// and the cause, a non-zero exit, and a store that stays consistent (it verifies, and every
// version committed before is still there, bit-identical).
//
// A full disk is a file size limit (RLIMIT_FSIZE, as `ulimit -f` sets it) on the child:
// past it a write fails (EFBIG) like on a full file system (ENOSPC). The child starts with
// SIGXFSZ at its default action (kill), as from a shell: strata must ignore it itself.
// A read-only store is one whose files and directory have no write permission; as root
// (the tests may run as root) the child drops CAP_DAC_OVERRIDE & co first, so that file
// modes bind it as they bind any user.
#include <gtest/gtest.h>
#include <sys/stat.h>

#include <filesystem>
#include <string>
#include <vector>

#include "store_check.h"

namespace {

namespace fs = std::filesystem;
using namespace strata::testing;
using strata::mapping::VersionRecord;

TEST(StoreFaults, DiskFullMidIngestFailsClearlyAndTheStoreResumes) {
  const std::string log = SmallLog(), poses = SmallPoses();
  Reference ref(SmallReference());
  const auto full = static_cast<double>(fs::file_size(fs::path(SmallReference()) / "store.sqlite"));
  const fs::path dir = TempDir("disk-full");
  const std::string store = (dir / "store").string();
  std::vector<VersionRecord> before;
  // The disk fills at 30 %, then (more room) at 60 % of the complete store's size.
  for (double fraction : {0.3, 0.6}) {
    const std::string where = "limit " + std::to_string(fraction);
    const fs::path out = dir / "ingest.out";
    const pid_t pid =
        Spawn({"ingest", log, "--store", store, "--poses", poses, "--version-every", "2"},
              {.output = out.string(), .max_file_bytes = static_cast<int64_t>(fraction * full)});
    const Exit e = Wait(pid);
    const std::string text = Slurp(out);
    EXPECT_EQ(e.signal, 0) << where << ": killed by signal " << e.signal << "\n" << text;
    EXPECT_EQ(e.code, 1) << where << ": " << text;
    // One line naming the store, the operation and the cause.
    EXPECT_NE(text.find("strata: error: store " + store + ": cannot commit version"),
              std::string::npos)
        << where << ": " << text;
    EXPECT_NE(text.find("(the file size limit of " +
                        std::to_string(static_cast<int64_t>(fraction * full)) +
                        " bytes (ulimit -f) was reached by " + store + "/store.sqlite"),
              std::string::npos)
        << where << ": " << text;
    // Consistent: it verifies, what was committed before is there, and every version is
    // the reference's.
    const auto v = Strata("verify --store " + store);
    EXPECT_EQ(v.exit_code, 0) << where << ": " << v.out;
    ExpectStillThere(before, store, where);
    ref.Check(store, /*complete=*/false, /*grids=*/true, where);
    const auto now = StoreVersions(store);
    EXPECT_GT(now.size(), before.size()) << where << ": no version fitted; adjust the limits";
    EXPECT_LT(now.size(), ref.versions().size()) << where << ": the disk never filled";
    before = now;
  }
  // Room again: the same command completes the job.
  const auto r =
      Strata("ingest " + log + " --store " + store + " --poses " + poses + " --version-every 2");
  ASSERT_EQ(r.exit_code, 0) << r.out;
  ExpectStillThere(before, store, "after the disk full");
  ref.Check(store, /*complete=*/true, /*grids=*/false, "after the disk full");
  fs::remove_all(dir);
}

/// Sets the write bits of `p` (and, recursively, of what it holds) on or off.
void Writable(const fs::path& p, bool on) {
  const auto bits = on ? fs::perms::owner_write
                       : fs::perms::owner_write | fs::perms::group_write | fs::perms::others_write;
  const auto op = on ? fs::perm_options::add : fs::perm_options::remove;
  if (fs::is_directory(p)) {
    for (const auto& e : fs::directory_iterator(p)) fs::permissions(e.path(), bits, op);
  }
  fs::permissions(p, bits, op);
}

TEST(StoreFaults, ReadOnlyStoreIsRefusedClearlyAndLeftUntouched) {
  const std::string log_b = SmallLogB();
  const fs::path dir = TempDir("read-only");
  for (const bool whole_dir : {true, false}) {
    // A store with one survey, made read-only (the whole directory, or only the database
    // file); then the second survey is ingested into it.
    const std::string store = (dir / (whole_dir ? "store-dir" : "store-file")).string();
    CopyStore(BaseStore(), store);
    const auto versions = StoreVersions(store);
    ASSERT_EQ(versions.size(), 4u);
    const std::string db_bytes = Slurp(fs::path(store) / "store.sqlite");
    if (whole_dir) {
      Writable(store, false);
    } else {
      fs::permissions(fs::path(store) / "store.sqlite",
                      fs::perms::owner_write | fs::perms::group_write | fs::perms::others_write,
                      fs::perm_options::remove);
    }
    const fs::path out = dir / "ingest.out";
    const Exit e = Wait(
        Spawn({"ingest", log_b, "--store", store}, {.output = out.string(), .drop_dac = true}));
    if (e.code == 124) {
      Writable(store, true);
      GTEST_SKIP() << "running as root without CAP_SETPCAP: cannot drop CAP_DAC_OVERRIDE, so "
                      "file modes cannot make a store read-only for the test";
    }
    const std::string text = Slurp(out);
    const std::string where = whole_dir ? "read-only directory" : "read-only database file";
    EXPECT_EQ(e.code, 1) << where << ": " << text;
    EXPECT_NE(text.find("strata: error: store " + store + " is read-only for this process"),
              std::string::npos)
        << where << ": " << text;
    // Reading still works (an auditor with a read-only copy), and nothing changed.
    const auto v = Wait(Spawn({"verify", "--store", store},
                              {.output = (dir / "verify.out").string(), .drop_dac = true}));
    EXPECT_EQ(v.code, 0) << where << ": " << Slurp(dir / "verify.out");
    Writable(store, true);
    EXPECT_TRUE(Slurp(fs::path(store) / "store.sqlite") == db_bytes) << where;
    ExpectStillThere(versions, store, where);
    EXPECT_EQ(StoreVersions(store).size(), 4u) << where;
    // Writable again, the ingest goes through.
    const auto r = Strata("ingest " + log_b + " --store " + store);
    EXPECT_EQ(r.exit_code, 0) << where << ": " << r.out;
    EXPECT_EQ(StoreVersions(store).size(), 5u) << where;
  }
  fs::remove_all(dir);
}

}  // namespace
