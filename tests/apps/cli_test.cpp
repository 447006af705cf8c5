// The strata CLI as a user runs it: exit codes, messages, counts.
#include <gtest/gtest.h>

#include <sys/stat.h>
#include <sys/wait.h>
#include <unistd.h>
#include "run_strata.h"

#include <array>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <nlohmann/json.hpp>
#include <sstream>

#include "strata/ingest/log_sample.h"
#include "strata/ingest/log_writer.h"

namespace {

using strata::testing::Strata;

class Cli : public ::testing::Test {
 protected:
  void SetUp() override {
    dir_ = std::filesystem::temp_directory_path() / ("strata-cli-" + std::to_string(getpid()));
    std::filesystem::create_directories(dir_);
  }
  void TearDown() override { std::filesystem::remove_all(dir_); }
  std::string Path(const std::string& name) const { return (dir_ / name).string(); }
  std::filesystem::path dir_;
};

TEST_F(Cli, HelpEverywhereAndUsageErrorsExit2) {
  for (const char* cmd :
       {"--help", "log --help", "log info --help", "log cat --help", "log sample --help"}) {
    const auto r = Strata(cmd);
    EXPECT_EQ(r.exit_code, 0) << cmd;
    EXPECT_NE(r.out.find("Usage"), std::string::npos) << cmd << ": " << r.out;
  }
  EXPECT_EQ(Strata("").exit_code, 2);
  EXPECT_EQ(Strata("log frobnicate").exit_code, 2);
  EXPECT_EQ(Strata("log info").exit_code, 2);
}

TEST_F(Cli, LogInfoCountsWhatTheWriterWrote) {
  std::map<std::string, int> expected;
  strata::ingest::ForEachSampleRecord(
      3.0, [&](const strata::proto::LogRecord& r) { ++expected[r.source()]; });
  const auto w = Strata("log sample --seconds 3 --out " + Path("a.slog"));
  ASSERT_EQ(w.exit_code, 0) << w.out;
  const auto r = Strata("log info --json " + Path("a.slog"));
  ASSERT_EQ(r.exit_code, 0) << r.out;
  const auto j = nlohmann::json::parse(r.out);
  for (const auto& [source, count] : expected) {
    EXPECT_EQ(j["sources"][source]["count"].get<int>(), count) << source;
  }
  EXPECT_EQ(j["sources"]["imu"]["rate_hz"].get<double>(), 200.0);
  EXPECT_EQ(j["problems"]["truncated_bytes"].get<int>(), 0);
  const auto text = Strata("log info " + Path("a.slog"));
  EXPECT_EQ(text.exit_code, 0);
  EXPECT_NE(text.out.find("multibeam"), std::string::npos);
}

TEST_F(Cli, CorruptLogIsADataErrorWithOneLineNamingTheOffset) {
  ASSERT_EQ(Strata("log sample --seconds 1 --out " + Path("b.slog")).exit_code, 0);
  std::fstream f(Path("b.slog"), std::ios::in | std::ios::out | std::ios::binary);
  f.seekp(5000);
  f.put('\x55');
  f.close();
  const auto r = Strata("log info " + Path("b.slog"));
  EXPECT_EQ(r.exit_code, 1);
  EXPECT_NE(r.out.find("strata: error:"), std::string::npos) << r.out;
  EXPECT_NE(r.out.find("byte offset"), std::string::npos) << r.out;
  const auto skip = Strata("log info --skip-corrupt " + Path("b.slog"));
  EXPECT_EQ(skip.exit_code, 0) << skip.out;
  EXPECT_NE(skip.out.find("skipped"), std::string::npos) << skip.out;
  EXPECT_EQ(Strata("log info " + Path("missing.slog")).exit_code, 1);
}

TEST_F(Cli, ALogThatIsNoRegularFileIsADataErrorSayingWhatItIs) {
  // The probe: `strata ingest /dev/zero` and a FIFO answered "internal error".
  ASSERT_EQ(::mkfifo(Path("pipe.slog").c_str(), 0600), 0);
  for (const auto& [log, what] : {std::pair<std::string, std::string>{"/dev/zero", "a device"},
                                  {Path("pipe.slog"), "a FIFO"}}) {
    for (const std::string& cmd :
         {"ingest " + log + " --store " + Path("store"), "log info " + log}) {
      const auto r = Strata(cmd);
      EXPECT_EQ(r.exit_code, 1) << cmd << ": " << r.out;
      EXPECT_NE(r.out.find(what), std::string::npos) << cmd << ": " << r.out;
      EXPECT_EQ(r.out.find("internal error"), std::string::npos) << cmd << ": " << r.out;
    }
  }
}

TEST_F(Cli, LogCatPrintsOneJsonObjectPerRecord) {
  ASSERT_EQ(Strata("log sample --seconds 0.5 --out " + Path("c.slog")).exit_code, 0);
  int expected = 0;
  strata::ingest::ForEachSampleRecord(0.5, [&](const strata::proto::LogRecord&) { ++expected; });
  const auto r = Strata("log cat " + Path("c.slog"));
  ASSERT_EQ(r.exit_code, 0);
  int lines = 0;
  std::istringstream in(r.out);
  for (std::string line; std::getline(in, line); ++lines) {
    const auto j = nlohmann::json::parse(line);
    EXPECT_TRUE(j.contains("t")) << line;
  }
  EXPECT_EQ(lines, expected);
}

TEST_F(Cli, EvalHelpAndErrors) {
  for (const char* cmd :
       {"eval --help", "eval ape --help", "eval rpe --help", "calibrate --help"}) {
    const auto h = Strata(cmd);
    EXPECT_EQ(h.exit_code, 0) << cmd;
    EXPECT_NE(h.out.find("Usage"), std::string::npos) << cmd << ": " << h.out;
  }
  std::ofstream(Path("bad.tum")) << "# t x y z qx qy qz qw\n1 0 0 0 0 0 0 1\n2 0 0 zero 0 0 0 1\n";
  const auto bad = Strata("eval ape --ref " + Path("bad.tum") + " --est " + Path("bad.tum"));
  EXPECT_EQ(bad.exit_code, 1);
  EXPECT_NE(bad.out.find(Path("bad.tum") + ":3"), std::string::npos) << bad.out;
  EXPECT_EQ(Strata("eval ape --align sim4 --ref " + Path("bad.tum") + " --est " + Path("bad.tum"))
                .exit_code,
            2);
}

TEST_F(Cli, EvalApeMatchesEvoOnFreiburgXyz) {
  // ../shared/data beside the project root (see its README); skipped where absent.
  const std::string data = std::string(STRATA_SOURCE_DIR) + "/../shared/data/trajectories/";
  if (!std::ifstream(data + "freiburg1_xyz-groundtruth.txt"))
    GTEST_SKIP() << "shared data not found: " << data;
  const auto r =
      Strata("eval ape --json --align se3 --ref " + data + "freiburg1_xyz-groundtruth.txt --est " +
             data + "freiburg1_xyz-rgbdslam.txt");
  ASSERT_EQ(r.exit_code, 0) << r.out;
  const auto j = nlohmann::json::parse(r.out);
  EXPECT_EQ(j["n"].get<int>(), 785);
  EXPECT_NEAR(j["rmse"].get<double>(), 0.013470089, 1e-6);  // expected-ape.json, se3
}

}  // namespace

TEST(CliSimulate, GnssOutageLeavesNoFixInItsWindow) {
  const auto dir =
      std::filesystem::temp_directory_path() / ("strata-cli-outage-" + std::to_string(getpid()));
  const auto s = Strata("simulate --scenario small --gnss-outage 20 --out " + dir.string());
  ASSERT_EQ(s.exit_code, 0) << s.out;
  std::ifstream site(dir / "truth" / "site.json");
  const auto w = nlohmann::json::parse(site)["surveys"][0]["gnss_outage_s"];
  ASSERT_EQ(w.size(), 2u);
  const double t0 = w[0].get<double>(), t1 = w[1].get<double>();
  EXPECT_NEAR(t1 - t0, 20.0, 1e-9);
  const auto cat = Strata("log cat " + (dir / "survey.slog").string());
  ASSERT_EQ(cat.exit_code, 0);
  int inside = 0, outside = 0;
  std::istringstream lines(cat.out);
  for (std::string line; std::getline(lines, line);) {
    if (line.find("\"source\":\"gnss\"") == std::string::npos) continue;
    const double t = nlohmann::json::parse(line)["t"].get<double>();
    (t >= t0 && t < t1 ? inside : outside)++;
  }
  EXPECT_EQ(inside, 0);
  EXPECT_GT(outside, 100);
  EXPECT_EQ(Strata("simulate --scenario small --gnss-outage -1 --out " + dir.string()).exit_code,
            2);
  std::filesystem::remove_all(dir);
}
