// strata ingest / versions / verify as a user runs them.
#include <gtest/gtest.h>

#include <unistd.h>
#include "run_strata.h"

#include <filesystem>
#include <nlohmann/json.hpp>
#include <set>

#include <Eigen/Core>
#include <fstream>
#include <map>

#include "strata/ingest/log_writer.h"
#include "strata/mapping/signing.h"
#include "strata/mapping/store.h"

namespace {

namespace fs = std::filesystem;

using strata::testing::Strata;

class IngestCli : public ::testing::Test {
 protected:
  static void SetUpTestSuite() {
    dir_ = fs::temp_directory_path() / ("strata-ingest-cli-" + std::to_string(getpid()));
    ASSERT_EQ(Strata("simulate --scenario small --duration 40 --out " + (dir_ / "sim").string())
                  .exit_code,
              0);
  }
  static void TearDownTestSuite() { fs::remove_all(dir_); }
  static std::string Log() { return (dir_ / "sim/survey.slog").string(); }
  static std::string Poses() { return (dir_ / "sim/truth/trajectory.tum").string(); }
  static fs::path dir_;
};
fs::path IngestCli::dir_;

TEST_F(IngestCli, IngestListVerifyAndIngestAgainIsANoOp) {
  const std::string store = (dir_ / "store-a").string();
  const auto r = Strata("ingest " + Log() + " --store " + store + " --poses " + Poses() +
                        " --version-every 10");
  ASSERT_EQ(r.exit_code, 0) << r.out;
  EXPECT_NE(r.out.find("committed 4 version(s)"), std::string::npos) << r.out;
  const auto list = Strata("versions --json --store " + store);
  ASSERT_EQ(list.exit_code, 0);
  const auto j = nlohmann::json::parse(list.out);
  ASSERT_EQ(j.size(), 4u);
  EXPECT_EQ(j[3]["parent"], 3);
  EXPECT_EQ(j[0]["source"]["log"], "survey.slog");
  EXPECT_GT(j[0]["counts"]["points"].get<int>(), 10000);
  EXPECT_EQ(Strata("verify --store " + store).exit_code, 0);
  // Against the published public key, and against someone else's.
  const auto pem = Strata("versions --public-key --store " + store);
  ASSERT_NE(pem.out.find("BEGIN PUBLIC KEY"), std::string::npos);
  const fs::path key = dir_ / "site-a.pub";
  std::ofstream(key) << pem.out;
  EXPECT_EQ(Strata("verify --store " + store + " --pubkey " + key.string()).exit_code, 0);
  const fs::path other = dir_ / "other.pub";
  std::ofstream(other) << strata::mapping::SiteKey::Generate().PublicPem();
  const auto bad = Strata("verify --store " + store + " --pubkey " + other.string());
  EXPECT_EQ(bad.exit_code, 1);
  EXPECT_NE(bad.out.find("version 1"), std::string::npos) << bad.out;
  const auto again = Strata("ingest " + Log() + " --store " + store + " --poses " + Poses());
  EXPECT_EQ(again.exit_code, 0);
  EXPECT_NE(again.out.find("already in the store"), std::string::npos) << again.out;
  EXPECT_EQ(nlohmann::json::parse(Strata("versions --json --store " + store).out).size(), 4u);
}

TEST_F(IngestCli, ASecondWriterGetsAClearError) {
  const std::string store = (dir_ / "store-b").string();
  ASSERT_EQ(Strata("ingest " + Log() + " --store " + store + " --poses " + Poses()).exit_code, 0);
  auto holder = strata::mapping::OpenSqliteStore(store, strata::mapping::OpenMode::kWrite);
  ASSERT_TRUE(holder.ok());
  const auto r = Strata("ingest " + Log() + " --store " + store + " --poses " + Poses());
  EXPECT_EQ(r.exit_code, 1);
  EXPECT_NE(r.out.find("another process"), std::string::npos) << r.out;
}

TEST_F(IngestCli, WithoutPosesTheLogIsLocalized) {
  const std::string store = (dir_ / "store-c").string();
  const auto r = Strata("ingest " + Log() + " --store " + store);
  ASSERT_EQ(r.exit_code, 0) << r.out;
  EXPECT_NE(r.out.find("localized"), std::string::npos) << r.out;
  const auto v = Strata("versions --json --store " + store);
  EXPECT_NE(v.out.find("strata localize"), std::string::npos) << v.out;
}

TEST_F(IngestCli, ExportTilesWritesAPyramid) {
  const std::string store = (dir_ / "store-e").string();
  ASSERT_EQ(Strata("ingest " + Log() + " --store " + store + " --poses " + Poses()).exit_code, 0);
  for (const char* format : {"png", "tif", "f32"}) {
    const fs::path out = dir_ / (std::string("tiles-") + format);
    const auto r =
        Strata("export tiles --store " + store + " --format " + format + " --out " + out.string());
    ASSERT_EQ(r.exit_code, 0) << r.out;
    std::set<int> zooms;
    int files = 0;
    for (const auto& e : fs::recursive_directory_iterator(out)) {
      if (!e.is_regular_file()) continue;
      ++files;
      zooms.insert(std::stoi(e.path().parent_path().parent_path().filename().string()));
      std::ifstream f(e.path(), std::ios::binary);
      std::string head(8, '\0');
      f.read(head.data(), 8);
      if (std::string(format) == "png") {
        EXPECT_EQ(head.substr(1, 3), "PNG") << e.path();
      } else if (std::string(format) == "tif") {
        EXPECT_EQ(head.substr(0, 2), "II") << e.path();
      } else {
        EXPECT_EQ(fs::file_size(e.path()), 256u * 256u * 4u) << e.path();
      }
    }
    EXPECT_GT(files, 4) << format;
    // Native zoom 21 at 40.7 N for 0.10 m voxels, down to the one-tile zoom.
    ASSERT_FALSE(zooms.empty());
    EXPECT_EQ(*zooms.rbegin(), 21) << format;
    EXPECT_GE(zooms.size(), 3u) << format;
  }
  const auto bad =
      Strata("export tiles --store " + store + " --format jpg --out " + (dir_ / "x").string());
  EXPECT_EQ(bad.exit_code, 2);
}

TEST_F(IngestCli, NoPosesAndNoNavigationIsADataError) {
  const std::string log = (dir_ / "no-nav.slog").string();
  {
    strata::proto::LogHeader h;
    h.mutable_site()->mutable_origin()->set_lat_deg(40.7);
    auto w = strata::ingest::LogWriter::Open(log, h);
    ASSERT_TRUE(w.ok());
    strata::proto::LogRecord rec;
    rec.set_t(1.7e9);
    rec.mutable_annotation()->set_text("nothing to navigate with");
    ASSERT_TRUE((*w)->Write(rec).ok());
    ASSERT_TRUE((*w)->Close().ok());
  }
  const auto r = Strata("ingest " + log + " --store " + (dir_ / "store-d").string());
  EXPECT_EQ(r.exit_code, 1);
  EXPECT_NE(r.out.find("--poses"), std::string::npos) << r.out;
  EXPECT_NE(r.out.find("no IMU records"), std::string::npos) << r.out;
}

// The kill -9 test is in crash_recovery_test.cpp (reliability_test).

}  // namespace

TEST_F(IngestCli, RegisterWritesTheCorrectedPosesAndBadFlagsAreClearErrors) {
  const std::string store = (dir_ / "store-r").string();
  const std::string out = (dir_ / "registered.tum").string();
  // Into an empty store with the true poses: each window aligns to the scans integrated
  // before it, and the poses stay within centimetres of the truth.
  const auto r = Strata("ingest " + Log() + " --store " + store + " --poses " + Poses() +
                        " --register --registered-poses " + out);
  ASSERT_EQ(r.exit_code, 0) << r.out;
  EXPECT_NE(r.out.find("registration: "), std::string::npos) << r.out;
  std::map<double, Eigen::Vector3d> truth;
  {
    std::ifstream f(Poses());
    double t, x, y, z, qx, qy, qz, qw;
    while (f >> t >> x >> y >> z >> qx >> qy >> qz >> qw) truth[t] = {x, y, z};
  }
  std::ifstream f(out);
  double t, x, y, z, qx, qy, qz, qw;
  size_t n = 0;
  double worst = 0;
  while (f >> t >> x >> y >> z >> qx >> qy >> qz >> qw) {
    ++n;
    auto it = truth.lower_bound(t - 1e-4);
    ASSERT_NE(it, truth.end());
    worst = std::max(worst, (it->second - Eigen::Vector3d(x, y, z)).norm());
    EXPECT_NEAR(qx * qx + qy * qy + qz * qz + qw * qw, 1.0, 1e-6);
  }
  EXPECT_GT(n, 100u);
  EXPECT_LT(worst, 0.05);
  const auto v = nlohmann::json::parse(Strata("versions --json --store " + store).out);
  EXPECT_NE(v.dump().find("registration"), std::string::npos) << v.dump();
  // Bad flags name themselves.
  const auto b = Strata("ingest " + Log() + " --store " + (dir_ / "store-r2").string() +
                        " --poses " + Poses() + " --boresight 1,2");
  EXPECT_EQ(b.exit_code, 2);
  EXPECT_NE(b.out.find("--boresight"), std::string::npos) << b.out;
  const auto w =
      Strata("ingest " + Log() + " --store " + (dir_ / "store-r3").string() + " --poses " +
             Poses() + " --register --registered-poses " + (dir_ / "no-such-dir/x.tum").string());
  EXPECT_EQ(w.exit_code, 1);
  EXPECT_NE(w.out.find("cannot write"), std::string::npos) << w.out;
}
