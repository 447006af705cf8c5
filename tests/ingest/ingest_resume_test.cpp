// The resume helpers of IngestLog (ingest/src/ingest_log_parts.h): the --registered-poses
// file cut back to the committed versions' poses, and the TUM line every pose writer writes.
#include <gtest/gtest.h>
#include <unistd.h>

#include <algorithm>
#include <filesystem>
#include <fstream>
#include <sstream>
#include <string>

#include "../../ingest/src/ingest_log_parts.h"

namespace strata::ingest {
namespace {

namespace fs = std::filesystem;

std::string Read(const fs::path& p) {
  std::ifstream in(p, std::ios::binary);
  std::stringstream ss;
  ss << in.rdbuf();
  return ss.str();
}

class KeepFirstLinesTest : public ::testing::Test {
 protected:
  void SetUp() override {
    path_ = fs::temp_directory_path() / ("strata-keep-lines-" + std::to_string(getpid()) + ".tum");
    std::ofstream(path_, std::ios::binary) << "1 a\n2 b\n3 c\n4 half a li";  // killed mid-line
  }
  void TearDown() override { fs::remove(path_); }
  fs::path path_;
};

TEST_F(KeepFirstLinesTest, KeepsExactlyTheCommittedPoses) {
  ASSERT_TRUE(detail::KeepFirstLines(path_.string(), 2).ok());
  EXPECT_EQ(Read(path_), "1 a\n2 b\n");
  // All complete lines: the partial one goes.
  std::ofstream(path_, std::ios::binary) << "1 a\n2 b\n3 c\n4 half";
  ASSERT_TRUE(detail::KeepFirstLines(path_.string(), 3).ok());
  EXPECT_EQ(Read(path_), "1 a\n2 b\n3 c\n");
}

TEST_F(KeepFirstLinesTest, AFileWithFewerPosesIsRefusedAndLeftAsItIs) {
  // Four committed scans, three complete lines (the fourth is cut): another file, or one
  // edited; a resume must not go on with poses missing.
  const auto r = detail::KeepFirstLines(path_.string(), 4);
  ASSERT_FALSE(r.ok());
  EXPECT_NE(r.error().message.find(path_.string()), std::string::npos) << r.error().message;
  EXPECT_NE(r.error().message.find("holds 3 complete poses"), std::string::npos)
      << r.error().message;
  EXPECT_NE(r.error().message.find("versions 4"), std::string::npos) << r.error().message;
  EXPECT_EQ(Read(path_), "1 a\n2 b\n3 c\n4 half a li");
  // A missing file holds none.
  const auto missing = detail::KeepFirstLines(path_.string() + ".none", 1);
  ASSERT_FALSE(missing.ok());
  EXPECT_NE(missing.error().message.find("holds 0 complete poses"), std::string::npos);
  EXPECT_FALSE(fs::exists(path_.string() + ".none"));
}

TEST(TumLine, IsOneWholeLineThatReadTumReadsBack) {
  const Eigen::Quaterniond q(Eigen::AngleAxisd(0.3, Eigen::Vector3d(1, 2, 3).normalized()));
  const std::string line = TumLine(12.5, Eigen::Vector3d(1.25, -2.5, 30.125), q);
  EXPECT_EQ(line.substr(0, 31), "12.500000 1.250000 -2.500000 30");
  EXPECT_EQ(std::count(line.begin(), line.end(), '\n'), 1);
  EXPECT_EQ(line.back(), '\n');
  // Absurd coordinates (a corrupt trajectory) still give one whole line: a resume of
  // --registered-poses counts them.
  const std::string huge = TumLine(1.0, Eigen::Vector3d(1e300, -1e300, 1e300), q);
  EXPECT_GT(huge.size(), 900u);
  EXPECT_EQ(std::count(huge.begin(), huge.end(), '\n'), 1);
  EXPECT_EQ(huge.back(), '\n');
  const fs::path path = fs::temp_directory_path() / ("strata-tum-" + std::to_string(getpid()));
  std::ofstream(path) << line << TumLine(13.5, Eigen::Vector3d(2, 0, 0), q);
  const auto t = PoseTrajectory::ReadTum(path.string());
  fs::remove(path);
  ASSERT_TRUE(t.ok()) << t.error().message;
  ASSERT_EQ(t->size(), 2u);
  EXPECT_NEAR((t->poses()[0].p_map - Eigen::Vector3d(1.25, -2.5, 30.125)).norm(), 0, 1e-9);
  EXPECT_NEAR(t->poses()[0].q_map_body.angularDistance(q), 0, 1e-8);
}

}  // namespace
}  // namespace strata::ingest
