/// @file registration.h
/// @brief Rigid point-to-plane ICP between two point sets (a pass against another pass,
/// or new soundings against the map's surface): the building block of drift correction.
///
/// Target normals from the 3D covariance of each target point's nearest neighbours (PCL
/// kd-tree). Each iteration pairs every transformed source point with its nearest target
/// point within `max_correspondence_m`, weights the point-to-plane residuals with Huber,
/// and takes a Gauss-Newton step on SE(3) (rotation about the source centroid).
///
/// Degeneracy (a flat floor does not fix the horizontal position, a straight trench does
/// not fix the position along it): the Gauss-Newton matrix, with rotations scaled by the
/// source's radius so that they compare with translations, is decomposed; directions
/// whose eigenvalue is below `degenerate_ratio` times the largest are not moved at all
/// (solution remapping, Zhang, Kaess and Singh, ICRA 2016). The result says which: the
/// alignment refuses to slide along what the surface does not constrain.
#pragma once

#include <Eigen/Geometry>
#include <string>
#include <vector>

#include "strata/result.h"

namespace strata::ingest {

struct IcpOptions {
  int max_iterations = 40;
  double max_correspondence_m = 1.0;
  double huber_m = 0.05;  ///< residuals beyond this are down-weighted
  int normal_neighbours = 12;
  double degenerate_ratio = 1e-3;
  double converged_m = 1e-5;  ///< step size (translation, and rotation x radius) that ends it
  size_t min_correspondences = 50;
  /// False with a reason naming the field for a value out of range (AlignPointToPlane's).
  bool IsValid(std::string* why) const;
};

struct IcpResult {
  /// Maps source points into the target's frame: p_target = T * p_source.
  Eigen::Isometry3d T_target_source = Eigen::Isometry3d::Identity();
  int iterations = 0;
  bool converged = false;
  size_t correspondences = 0;
  double rms_m = 0;  ///< point-to-plane RMS of the inliers at the end
  /// Eigenvalues of the scaled Gauss-Newton matrix per correspondence, ascending.
  Eigen::Matrix<double, 6, 1> eigenvalues = Eigen::Matrix<double, 6, 1>::Zero();
  /// Directions left unmoved as not constrained by the surface (0 = fully constrained),
  /// and a description of them ("translation x, translation y, rotation z").
  int degenerate_directions = 0;
  std::string degenerate;
};

/// Aligns `source` to `target` from `initial`. Errors (kInvalidArgument): fewer points
/// than normal_neighbours in the target or than min_correspondences in the source;
/// (kNotFound) fewer than min_correspondences pairs within max_correspondence_m.
Result<IcpResult> AlignPointToPlane(
    const std::vector<Eigen::Vector3f>& source, const std::vector<Eigen::Vector3f>& target,
    const Eigen::Isometry3d& initial = Eigen::Isometry3d::Identity(),
    const IcpOptions& options = {});

}  // namespace strata::ingest
