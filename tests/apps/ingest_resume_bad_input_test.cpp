// Bad input across a resume (the kill harness of store_check.h): a ping logged late across
// a version boundary, other settings than the interrupted run's, no scan with a pose left.
#include <gtest/gtest.h>

#include <chrono>
#include <filesystem>
#include <fstream>
#include <nlohmann/json.hpp>
#include <string>
#include <vector>

#include "log_edit.h"
#include "store_check.h"

namespace {

namespace fs = std::filesystem;
namespace proto = strata::proto;
using namespace strata::testing;

class IngestResumeBadInput : public PerTestDir {
 protected:
  /// `cmd` (an ingest into `store`) killed once the store holds two versions: the versions
  /// the kill left if it landed between two of them (the log not complete), else none.
  static VersionList KillBetweenVersions(const std::vector<std::string>& cmd,
                                         const std::string& store) {
    VersionList seen;
    KillWhen(
        Spawn(cmd), [&] { return StoreVersions(store).size() >= 2; }, std::chrono::milliseconds(0),
        [&] { seen = StoreVersions(store); });
    if (!seen.empty() && nlohmann::json::parse(seen.back().parameters).value("log_complete", false))
      seen.clear();
    return seen;
  }
};

TEST_F(IngestResumeBadInput, APingLoggedLateAcrossAVersionBoundarySurvivesAResume) {
  // A ping logged 3 s late (its own timestamp, read after later pings) lands in a version
  // whose predecessor's data time already covers it. An ingest killed between the two
  // versions must still integrate it when it resumes: resume goes by record position.
  Log log = ReadLog(SmallLog());
  const auto pings = Pings(log);
  const size_t q = pings[pings.size() / 2];
  const double t_q = log.records[q].t();
  size_t p = pings.size() / 2;  // the first ping 3 s later: the late ping is read after it
  while (p + 1 < pings.size() && log.records[pings[p]].t() < t_q + 3) ++p;
  const double t_p = log.records[pings[p]].t();
  const proto::LogRecord late = log.records[q];
  log.records.insert(log.records.begin() + static_cast<std::ptrdiff_t>(pings[p]) + 1, late);
  log.records.erase(log.records.begin() + static_cast<std::ptrdiff_t>(q));
  WriteLog(Path("late.slog"), log.header, log.records);
  const std::string args = " --poses " + SmallPoses() + " --version-every 2";
  ASSERT_EQ(Strata("ingest " + Path("late.slog") + " --store " + Path("ref") + args).exit_code, 0);
  Reference ref(Path("ref"));
  // The version the late ping is read in (with the ping before it), and its predecessor's
  // data time.
  size_t k = 0;
  while (k < ref.versions().size() && ref.versions()[k].data_t1_s < t_p) ++k;
  ASSERT_GT(k, 0u);
  ASSERT_LT(k, ref.versions().size());
  ASSERT_GE(ref.versions()[k - 1].data_t1_s, t_q) << "the late ping is not behind a boundary";
  const bool landed = KillAndResume(
      Path("store"), Path("late.slog"), {"--poses", SmallPoses(), "--version-every", "2"}, k,
      [](const std::string&) {}, [&](const VersionList& seen) { return seen.size() == k; },
      [&](const std::string& store, const VersionList& seen) {
        ref.Check(store, /*complete=*/true, /*grids=*/false,
                  "resumed after version " + std::to_string(seen.back().id));
      });
  EXPECT_TRUE(landed) << "no kill landed between versions " << k << " and " << k + 1;
}

TEST_F(IngestResumeBadInput, AResumeWithOtherSettingsIsRefusedAndWritesNothing) {
  // Killed between versions with --weight 0.5, then run again with the default weight:
  // refused, naming the setting, with nothing written; with the first options it resumes.
  for (int attempt = 0; attempt < 5; ++attempt) {
    const std::string store = Path("store-" + std::to_string(attempt));
    const std::vector<std::string> cmd = {"ingest",   SmallLog(),   "--store",         store,
                                          "--poses",  SmallPoses(), "--version-every", "2",
                                          "--weight", "0.5"};
    const VersionList seen = KillBetweenVersions(cmd, store);
    if (seen.empty()) continue;  // the kill missed the window: try again
    const auto other = Strata("ingest " + SmallLog() + " --store " + store + " --poses " +
                              SmallPoses() + " --version-every 2");
    EXPECT_EQ(other.exit_code, 1) << other.out;
    EXPECT_NE(other.out.find("interrupted after version " + std::to_string(seen.back().id)),
              std::string::npos)
        << other.out;
    EXPECT_NE(other.out.find("weight: 0.5 -> 1.0"), std::string::npos) << other.out;
    EXPECT_EQ(StoreVersions(store).size(), seen.size()) << "a refused resume wrote a version";
    const auto same = Strata(CommandLine(cmd));
    ASSERT_EQ(same.exit_code, 0) << same.out;
    const auto after = StoreVersions(store);
    ASSERT_GT(after.size(), seen.size());
    EXPECT_TRUE(nlohmann::json::parse(after.back().parameters).value("log_complete", false));
    return;
  }
  FAIL() << "no kill landed between two versions in 5 attempts";
}

TEST_F(IngestResumeBadInput, AResumeThatFindsNoScanWithAPoseLeftReportsTheLogDone) {
  // Killed between versions; the trajectory (the same file) then ends at the last committed
  // version's data time, so nothing is left to integrate: the resume reports the log as
  // done, with its versions, and writes no empty version.
  for (int attempt = 0; attempt < 5; ++attempt) {
    const std::string store = Path("store-" + std::to_string(attempt));
    const std::string poses = Path("poses-" + std::to_string(attempt) + ".tum");
    fs::copy_file(SmallPoses(), poses);
    const std::vector<std::string> cmd = {"ingest",  SmallLog(), "--store",         store,
                                          "--poses", poses,      "--version-every", "2"};
    const VersionList seen = KillBetweenVersions(cmd, store);
    if (seen.empty()) continue;  // the kill missed the window: try again
    WriteTumUntil(SmallPoses(), poses, seen.back().data_t1_s);
    const auto again = Strata(CommandLine(cmd));
    ASSERT_EQ(again.exit_code, 0) << again.out;
    EXPECT_NE(again.out.find("is already in the store"), std::string::npos) << again.out;
    EXPECT_EQ(StoreVersions(store).size(), seen.size()) << "a resume with nothing left wrote";
    return;
  }
  FAIL() << "no kill landed between two versions in 5 attempts";
}

}  // namespace
