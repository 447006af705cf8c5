/// @file consistency.h
/// @brief Cross-pass consistency of a survey: how well overlapping passes agree on the
/// floor's height, cell by cell (`strata eval consistency`). A trajectory error shows as
/// passes that disagree where they overlap, without any ground truth, so it is the
/// quality figure of drift correction (issue: SLAM) and of a survey as delivered.
///
/// Method:
/// 1. The trajectory is split into passes at turns: a pass ends where the course over
///    ground (over +-2 s) leaves the pass's mean course by more than `pass_turn_deg`.
///    Passes shorter than `min_pass_length_m` (the turns themselves) are left out.
/// 2. Every scan of the log is prepared as `strata ingest` does (ScanPreparer) at the
///    trajectory's pose, and its points are binned per pass into square map-ENU cells of
///    `cell_m`.
/// 3. Per pass and cell with at least `min_points`, a plane z = a + b dx + c dy is fitted
///    by least squares about the cell centre (so that a slope sampled differently by two
///    passes is not taken for a height difference); its height at the centre is the
///    pass's height there. Cells steeper than `max_slope` (walls: no height field) are
///    left out and counted.
/// 4. For every cell seen by two or more passes, every pair of passes gives one
///    difference; the report has their RMS, median and 95th percentile of |d|.
#pragma once

#include <cstdint>
#include <string>
#include <vector>

#include "strata/ingest/pose_trajectory.h"
#include "strata/ingest/scan_prep.h"
#include "strata/result.h"

namespace strata::ingest {

struct ConsistencyOptions {
  double cell_m = 0.5;
  double pass_turn_deg = 30;
  double min_pass_length_m = 10;
  int min_points = 4;      ///< per pass and cell
  double max_slope = 1.0;  ///< rise over run; steeper cells are left out
  ScanPrepOptions prep;
  /// False with a reason naming the field ("prep: ..." for its own) if out of range.
  bool IsValid(std::string* why) const;
};

/// One pass of the trajectory.
struct ConsistencyPass {
  int id = 0;
  double t0_s = 0, t1_s = 0;
  double length_m = 0;
  double course_deg = 0;  ///< mean course, degrees clockwise from north
  bool used = true;       ///< false: shorter than min_pass_length_m
  uint64_t scans = 0, points = 0;
};

struct ConsistencyReport {
  double rms_m = 0;         ///< RMS of the pairwise height differences
  double median_abs_m = 0;  ///< of |d|
  double p95_abs_m = 0;
  uint64_t cells = 0;        ///< cells seen by two or more passes
  uint64_t pairs = 0;        ///< pass pairs over those cells (differences)
  uint64_t steep_cells = 0;  ///< overlapping cells left out as steeper than max_slope
  double overlap_area_m2 = 0;
  std::vector<ConsistencyPass> passes;
};

/// Splits a trajectory into passes (step 1). Passes tile [front, back] in time.
std::vector<ConsistencyPass> SplitPasses(const PoseTrajectory& poses,
                                         const ConsistencyOptions& options);

/// Step 2's soundings: the map-frame points of every scan of the log prepared at the
/// trajectory's pose, one list per pass (empty for passes not `used`); scan counts go to
/// `passes`. Errors: the log's.
Result<std::vector<std::vector<Eigen::Vector3f>>> PointsByPass(const std::string& log_path,
                                                               const PoseTrajectory& poses,
                                                               std::vector<ConsistencyPass>& passes,
                                                               const ScanPrepOptions& prep = {});

/// PointsByPass's soundings with the time of the scan each came from.
struct TimedPoints {
  std::vector<Eigen::Vector3f> points;
  std::vector<double> t_s;               ///< one per point
  std::vector<Eigen::Vector3f> origins;  ///< one per point: its scan's sensor origin
};

/// As PointsByPass, each point with its scan time (for drift correction, ingest/slam.h).
/// `stats`, if given, gets the preparation counts; scans outside the trajectory (before its
/// first pass or without a pose) count as `no_pose` whether their pass is used or not.
Result<std::vector<TimedPoints>> TimedPointsByPass(const std::string& log_path,
                                                   const PoseTrajectory& poses,
                                                   std::vector<ConsistencyPass>& passes,
                                                   const ScanPrepOptions& prep = {},
                                                   ScanPrepStats* stats = nullptr);

/// Steps 2-4 for the scans of the log at `log_path` along `poses`. Errors: the log's
/// (kIo, kCorrupt, ...), kInvalidArgument for options out of range, kNotFound when no two
/// passes overlap (nothing to compare).
Result<ConsistencyReport> EvaluateConsistency(const std::string& log_path,
                                              const PoseTrajectory& poses,
                                              const ConsistencyOptions& options = {});

}  // namespace strata::ingest
