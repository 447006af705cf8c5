// The state of strata slam's iterations (slam.cpp) and the solve of one iteration
// (slam_solve.cpp): correspondences, normal equations and the sparse solve.
#pragma once

#include <Eigen/Dense>
#include <algorithm>
#include <cmath>
#include <string>
#include <vector>

#include "slam_pass_cloud.h"
#include "strata/ingest/slam.h"

namespace strata::ingest::slam_detail {

using Vec6 = Eigen::Matrix<double, 6, 1>;

/// The nodes of the correction: times, current positions (rotation centres), and the
/// correction accumulated over the iterations [w v].
struct Nodes {
  double t0 = 0, spacing = 1;
  std::vector<double> t;
  std::vector<Eigen::Vector3d> c;
  std::vector<Vec6> acc;
  size_t size() const { return t.size(); }
  /// The two nodes around `time` and their weights (clamped at the ends).
  void Weights(double time, int& a, double& ua, int& b, double& ub) const {
    const int n = static_cast<int>(t.size());
    a = std::clamp(static_cast<int>(std::floor((time - t0) / spacing)), 0, n - 2);
    b = a + 1;
    ub = std::clamp((time - t[a]) / (t[b] - t[a]), 0.0, 1.0);
    ua = 1 - ub;
  }
};

/// What the iterations work on: the passes' soundings (moved by every update), the nodes,
/// the priors in information form [w v], and the output poses at the input's times. Set up
/// once from the trajectory and the subsampled passes (slam.cpp).
struct SlamState {
  SlamState(const PoseTrajectory& poses, const SlamOptions& o, std::vector<PassCloud> passes);

  std::vector<PassCloud> clouds;
  Nodes nodes;
  int K = 0;  ///< the trajectory's nodes
  /// The boresight, if estimated, is one more "node" after the trajectory's (index KB,
  /// else -1): its rotation part is the mount correction, its translation part is held at
  /// zero. N: the unknown blocks, K or K + 1.
  int KB = -1;
  int N = 0;
  Vec6 bore_acc, bore_info;
  std::vector<Vec6> abs_info;  ///< absolute prior per node
  Vec6 odo_info;               ///< odometry prior per node step
  std::vector<Pose> out_poses;
  const std::vector<double>& out_t;
  double point_info = 0, normal_radius = 0, cell_m = 0;
};

/// The linearise-and-solve half of one iteration (`iter` from 0): correspondences between
/// the overlapping passes (their counts and residual statistics into `it_rep`), the normal
/// equations with the priors, and their solution dx, [w v] per node and then the
/// boresight's. Errors: kNotFound (naming `log_path`) when no two passes overlap,
/// kInternal for a singular or non-finite solve.
Result<Eigen::VectorXd> SolveIteration(SlamState& s, const SlamOptions& o, int iter,
                                       const std::string& log_path, SlamIteration& it_rep);

}  // namespace strata::ingest::slam_detail
