// Ingests with registration killed between versions and run again (the kill harness of
// store_check.h): they commit the versions, parameters and registered poses of an
// uninterrupted run.
#include <gtest/gtest.h>

#include <algorithm>
#include <filesystem>
#include <nlohmann/json.hpp>
#include <string>
#include <vector>

#include "store_check.h"

namespace {

namespace fs = std::filesystem;
using namespace strata::testing;

class IngestResume : public PerTestDir {
 protected:
  /// The second survey (SmallLogB) ingested with `args` into a copy of BaseStore(), killed
  /// between two of its versions after the `base` of the store and run again: the versions,
  /// parameters included, are those of `ref` (the uninterrupted run), and so are the
  /// registered poses written (--registered-poses) if `ref_poses` names those of `ref`.
  void ExpectAResumeGivesTheReference(Reference& ref, size_t base, std::vector<std::string> args,
                                      const std::string& what, const std::string& ref_poses = "") {
    const size_t k = base + (ref.versions().size() - base) / 2;
    const std::string poses = Path("resumed.tum");
    if (!ref_poses.empty()) args.insert(args.end(), {"--registered-poses", poses});
    const bool landed = KillAndResume(
        Path("store"), SmallLogB(), args, k,
        [&](const std::string& store) {
          CopyStore(BaseStore(), store);
          fs::remove(poses);
        },
        [&](const VersionList& seen) {
          return seen.size() > base && seen.size() < ref.versions().size();
        },
        [&](const std::string& store, const VersionList& seen) {
          ref.Check(store, /*complete=*/true, /*grids=*/false,
                    what + " resumed after version " + std::to_string(seen.back().id));
          const auto got = StoreVersions(store);
          for (size_t i = 0; i < got.size() && i < ref.versions().size(); ++i)
            EXPECT_EQ(got[i].parameters, ref.versions()[i].parameters) << "v" << got[i].id;
          // Each scan's pose once, in order: none lost to a buffer, none written twice.
          if (!ref_poses.empty()) {
            const std::string a = Slurp(poses), b = Slurp(ref_poses);
            EXPECT_TRUE(!b.empty() && a == b)
                << what << ": the registered poses differ from the uninterrupted run's ("
                << std::count(a.begin(), a.end(), '\n') << " lines, "
                << std::count(b.begin(), b.end(), '\n') << ")";
          }
        });
    EXPECT_TRUE(landed) << "no kill landed between the versions of the second survey";
  }
};

TEST_F(IngestResume, AnIngestWithRegistrationResumesFromTheCorrectionItHadCommitted) {
  // A second survey registered (causally) against the first one's map carries a
  // correction from window to window. Killed between versions and run again, the ingest
  // must continue from the correction of its last committed version (kept in that
  // version's parameters), so that it commits exactly the versions of an uninterrupted run.
  const std::vector<std::string> args = {"--version-every", "4", "--register", "--register-causal"};
  CopyStore(BaseStore(), Path("ref"));
  const size_t base = StoreVersions(Path("ref")).size();
  const auto r = Strata("ingest " + SmallLogB() + " --store " + Path("ref") +
                        " --version-every 4 --register --register-causal --registered-poses " +
                        Path("ref.tum"));
  ASSERT_EQ(r.exit_code, 0) << r.out;
  Reference ref(Path("ref"));
  ASSERT_GE(ref.versions().size(), base + 6);
  // The correction is not zero at some boundary, so a resume that dropped it would show.
  bool carried = false;
  for (size_t i = base; i < ref.versions().size(); ++i) {
    const auto p = nlohmann::json::parse(ref.versions()[i].parameters);
    for (double c : p.at("registration_state").at("c").get<std::vector<double>>())
      carried |= c != 0.0;
  }
  ASSERT_TRUE(carried) << r.out;
  // The parameters too: the registration state of every version as in the reference.
  ExpectAResumeGivesTheReference(ref, base, args, "registered ingest", Path("ref.tum"));
}

TEST_F(IngestResume, ASmoothedRegistrationResumesToTheVersionsOfAnUninterruptedRun) {
  // Smoothed (the default): the first pass aligns the whole log to the map as it was
  // before the log, also when the ingest resumes, so the resumed ingest integrates at the
  // same smoothed poses and commits the versions an uninterrupted run does, bit for bit.
  const std::vector<std::string> args = {"--version-every", "4", "--register"};
  CopyStore(BaseStore(), Path("ref"));
  const size_t base = StoreVersions(Path("ref")).size();
  const auto r = Strata("ingest " + SmallLogB() + " --store " + Path("ref") +
                        " --version-every 4 --register --registered-poses " + Path("ref.tum"));
  ASSERT_EQ(r.exit_code, 0) << r.out;
  Reference ref(Path("ref"));
  ASSERT_GE(ref.versions().size(), base + 6);
  const auto p = nlohmann::json::parse(ref.versions().back().parameters);
  EXPECT_TRUE(p.at("registration").at("smoothed").get<bool>());
  EXPECT_FALSE(p.contains("registration_state"));  // nothing to carry: the first pass redoes it
  // Some window aligned (else the smoothing is not tested).
  EXPECT_EQ(r.out.find("registration: 0 windows"), std::string::npos) << r.out;
  EXPECT_EQ(r.out.find(" 0 aligned"), std::string::npos) << r.out;
  ExpectAResumeGivesTheReference(ref, base, args, "smoothed registered ingest", Path("ref.tum"));
}

}  // namespace
