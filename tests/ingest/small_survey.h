// Test fixture: the simulated `small` survey (its log and true trajectory), made once per
// test suite in /tmp/strata-small-survey-PID and removed after it.
#pragma once

#include <gtest/gtest.h>
#include <unistd.h>

#include <filesystem>
#include <string>

#include "strata/ingest/pose_trajectory.h"
#include "strata/sim/simulator.h"

namespace strata::ingest {

class SmallSurvey : public ::testing::Test {
 protected:
  static void SetUpTestSuite() {
    dir_ = std::filesystem::temp_directory_path() /
           ("strata-small-survey-" + std::to_string(::getpid()));
    sim::SimOptions c;
    ASSERT_TRUE(sim::ScenarioConfig("small", c));
    ASSERT_TRUE(sim::Simulate(c, dir_.string()).ok());
  }
  static void TearDownTestSuite() { std::filesystem::remove_all(dir_); }
  static std::string Log() { return (dir_ / "survey.slog").string(); }
  static PoseTrajectory Truth() {
    return *PoseTrajectory::ReadTum((dir_ / "truth/trajectory.tum").string());
  }
  static inline std::filesystem::path dir_;
};

}  // namespace strata::ingest
