// A scan's identity and a site's (issue 36 cases 5 and 10, tests/BAD_INPUTS.md): the same
// pings brought again by another log are integrated once, and a log of another site at the
// same origin is refused.
#include <gtest/gtest.h>

#include <filesystem>
#include <string>
#include <vector>

#include "log_edit.h"
#include "store_check.h"

namespace {

namespace fs = std::filesystem;
namespace proto = strata::proto;
using namespace strata::testing;

class IngestIdentity : public PerTestDir {
 protected:
  /// `strata ingest LOG --store STORE --poses TRUTH EXTRA`.
  static strata::testing::Run Ingest(const std::string& log, const std::string& store,
                                     const std::string& extra = "") {
    return Strata("ingest " + log + " --store " + store + " --poses " + SmallPoses() + " " + extra);
  }
};

// Issue 36 case 5: a log cut at a version boundary is ingested, then the whole log (another
// file, so another log to the store): the second ingest leaves out the pings the first
// integrated and the store is bit for bit the store of one uninterrupted ingest. The whole
// log brought a third time, in another file again, adds nothing.
TEST_F(IngestIdentity, APrefixThenTheWholeLogIntegratesEachPingOnce) {
  Reference ref(SmallReference());  // the log in one ingest, --version-every 2
  ASSERT_GE(ref.versions().size(), 3u);
  const Log log = ReadLog(SmallLog());
  const double cut_t = ref.versions()[1].data_t0_s;  // the first scan of the second version
  std::vector<proto::LogRecord> prefix;
  for (const auto& r : log.records) {
    if (r.t() >= cut_t) break;
    prefix.push_back(r);
  }
  WriteLog(Path("prefix.slog"), log.header, prefix);
  const std::string store = Path("store");
  const auto p = Ingest(Path("prefix.slog"), store, "--version-every 2");
  ASSERT_EQ(p.exit_code, 0) << p.out;
  const auto w = Ingest(SmallLog(), store, "--version-every 2");
  ASSERT_EQ(w.exit_code, 0) << w.out;
  const uint64_t first = ref.versions()[0].pings;
  EXPECT_NE(w.out.find(std::to_string(first) + " scan(s) already in the store"), std::string::npos)
      << w.out;
  const auto got = StoreVersions(store);
  ASSERT_EQ(got.size(), ref.versions().size());
  for (size_t i = 0; i < got.size(); ++i) {
    EXPECT_EQ(strata::mapping::ToHex(got[i].delta_hash),
              strata::mapping::ToHex(ref.versions()[i].delta_hash))
        << "version " << got[i].id;
    EXPECT_EQ(got[i].pings, ref.versions()[i].pings) << "version " << got[i].id;
  }
  EXPECT_TRUE(GridAt(store, got.back().id) == ref.Grid(got.back().id));
  // The whole log again in another file (one more record at its end, so another SHA-256):
  // every ping is known, no version is written.
  std::vector<proto::LogRecord> again = log.records;
  for (const auto& r : log.records) {
    if (r.has_multibeam() || r.has_range_scan() || r.has_sound_speed_profile()) continue;
    again.push_back(r);  // a navigation record, once more at the end
    again.back().set_t(log.records.back().t() + 1);
    break;
  }
  ASSERT_GT(again.size(), log.records.size());
  WriteLog(Path("again.slog"), log.header, again);
  const auto a = Ingest(Path("again.slog"), store, "--version-every 2");
  ASSERT_EQ(a.exit_code, 0) << a.out;
  EXPECT_NE(a.out.find(std::to_string(Pings(log).size()) + " scan(s) already in the store"),
            std::string::npos)
      << a.out;
  EXPECT_EQ(StoreVersions(store).size(), got.size());
}

// Issue 36 case 10: a site is its name as well as its origin. A log of another site at
// the same origin is refused; one that names no site is not; the log already in the store
// is still found as ingested.
TEST_F(IngestIdentity, LogOfAnotherSiteAtTheSameOriginIsRefused) {
  Log log = ReadLog(SmallLog());
  const std::string store = Path("store");
  CopyStore(BaseStore(), store);
  const auto before = StoreVersions(store);
  const std::string db = Slurp(fs::path(store) / "store.sqlite");
  const std::string site = log.header.site().name();
  log.header.mutable_site()->set_name("other-pit");
  WriteLog(Path("other.slog"), log.header, log.records);
  const auto r = Ingest(Path("other.slog"), store);
  EXPECT_EQ(r.exit_code, 1) << r.out;
  EXPECT_NE(r.out.find("strata: error: log " + Path("other.slog") +
                       " is of site 'other-pit', but the store is of site '" + site + "' (store " +
                       store + "); nothing was written"),
            std::string::npos)
      << r.out;
  EXPECT_TRUE(Slurp(fs::path(store) / "store.sqlite") == db);
  log.header.mutable_site()->set_name("");  // names no site: the origin decides
  WriteLog(Path("unnamed.slog"), log.header, log.records);
  const auto u = Ingest(Path("unnamed.slog"), store);
  EXPECT_EQ(u.exit_code, 0) << u.out;  // taken in: its pings are the store's already
  EXPECT_NE(u.out.find("scan(s) already in the store"), std::string::npos) << u.out;
  EXPECT_EQ(StoreVersions(store).size(), before.size());
}

}  // namespace
