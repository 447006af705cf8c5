// Point-to-plane ICP with degeneracy-aware updates (registration.h). PCL's kd-tree
// stays in this file.
#include "strata/ingest/registration.h"

#include <pcl/kdtree/kdtree_flann.h>
#include <pcl/point_types.h>

#include <Eigen/Dense>
#include <cmath>

namespace strata::ingest {

namespace {

using Vec6 = Eigen::Matrix<double, 6, 1>;
using Mat6 = Eigen::Matrix<double, 6, 6>;

pcl::PointCloud<pcl::PointXYZ>::Ptr ToCloud(const std::vector<Eigen::Vector3f>& pts) {
  auto cloud = pcl::make_shared<pcl::PointCloud<pcl::PointXYZ>>();
  cloud->reserve(pts.size());
  for (const auto& p : pts) cloud->push_back({p.x(), p.y(), p.z()});
  return cloud;
}

constexpr const char* kDirection[6] = {"rotation x",    "rotation y",    "rotation z",
                                       "translation x", "translation y", "translation z"};

}  // namespace

Result<IcpResult> AlignPointToPlane(const std::vector<Eigen::Vector3f>& source,
                                    const std::vector<Eigen::Vector3f>& target,
                                    const Eigen::Isometry3d& initial, const IcpOptions& o) {
  if (std::string why; !o.IsValid(&why))
    return MakeError(ErrorCode::kInvalidArgument, "registration options: " + why);
  if (target.size() < static_cast<size_t>(std::max(o.normal_neighbours, 3)) ||
      source.size() < o.min_correspondences)
    return MakeError(ErrorCode::kInvalidArgument,
                     "registration: " + std::to_string(source.size()) + " source and " +
                         std::to_string(target.size()) + " target points are too few");
  // Target normals: the least-variance direction of each point's neighbourhood.
  auto cloud = ToCloud(target);
  pcl::KdTreeFLANN<pcl::PointXYZ> tree;
  tree.setInputCloud(cloud);
  std::vector<Eigen::Vector3d> normals(target.size());
  std::vector<bool> has_normal(target.size(), false);
  {
    std::vector<int> idx;
    std::vector<float> d2;
    for (size_t i = 0; i < target.size(); ++i) {
      if (tree.nearestKSearch((*cloud)[i], o.normal_neighbours, idx, d2) < 3) continue;
      Eigen::Vector3d mean = Eigen::Vector3d::Zero();
      for (int j : idx) mean += target[static_cast<size_t>(j)].cast<double>();
      mean /= static_cast<double>(idx.size());
      Eigen::Matrix3d cov = Eigen::Matrix3d::Zero();
      for (int j : idx) {
        const Eigen::Vector3d d = target[static_cast<size_t>(j)].cast<double>() - mean;
        cov += d * d.transpose();
      }
      const Eigen::SelfAdjointEigenSolver<Eigen::Matrix3d> es(cov);
      // A neighbourhood that is a line or a point has no plane.
      if (!(es.eigenvalues()(1) > 1e-12)) continue;
      normals[i] = es.eigenvectors().col(0);
      has_normal[i] = true;
    }
  }

  IcpResult r;
  r.T_target_source = initial;
  std::vector<int> idx(1);
  std::vector<float> d2(1);
  const double max_d2 = o.max_correspondence_m * o.max_correspondence_m;
  for (r.iterations = 1; r.iterations <= o.max_iterations; ++r.iterations) {
    // Transformed source, its centroid and radius (rotations about the centroid, scaled
    // by the radius to compare with translations).
    std::vector<Eigen::Vector3d> moved(source.size());
    Eigen::Vector3d c = Eigen::Vector3d::Zero();
    for (size_t i = 0; i < source.size(); ++i) {
      moved[i] = r.T_target_source * source[i].cast<double>();
      c += moved[i];
    }
    c /= static_cast<double>(source.size());
    double radius2 = 0;
    for (const auto& p : moved) radius2 += (p - c).squaredNorm();
    const double radius = std::max(std::sqrt(radius2 / static_cast<double>(moved.size())), 1e-3);

    Mat6 h = Mat6::Zero();
    Vec6 g = Vec6::Zero();
    double sum_r2 = 0;
    size_t n = 0;
    for (const auto& p : moved) {
      const pcl::PointXYZ q(static_cast<float>(p.x()), static_cast<float>(p.y()),
                            static_cast<float>(p.z()));
      if (tree.nearestKSearch(q, 1, idx, d2) < 1 || d2[0] > max_d2) continue;
      const size_t k = static_cast<size_t>(idx[0]);
      if (!has_normal[k]) continue;
      const Eigen::Vector3d& nrm = normals[k];
      const double res = nrm.dot(p - target[k].cast<double>());
      Vec6 j;
      j.head<3>() = (p - c).cross(nrm) / radius;
      j.tail<3>() = nrm;
      const double w = std::abs(res) <= o.huber_m ? 1.0 : o.huber_m / std::abs(res);
      h += w * j * j.transpose();
      g += w * j * res;
      sum_r2 += res * res;
      ++n;
    }
    if (n < o.min_correspondences)
      return MakeError(ErrorCode::kNotFound,
                       "registration: only " + std::to_string(n) + " point pairs within " +
                           std::to_string(o.max_correspondence_m) + " m (need " +
                           std::to_string(o.min_correspondences) + ")");
    r.correspondences = n;
    r.rms_m = std::sqrt(sum_r2 / static_cast<double>(n));
    // Solve only where the surface constrains the pose.
    const Eigen::SelfAdjointEigenSolver<Mat6> es(h);
    const Vec6 lambda = es.eigenvalues();
    r.eigenvalues = lambda / static_cast<double>(n);
    const double floor = o.degenerate_ratio * lambda(5);
    Vec6 step = Vec6::Zero();
    r.degenerate_directions = 0;
    r.degenerate.clear();
    for (int i = 0; i < 6; ++i) {
      const Vec6 v = es.eigenvectors().col(i);
      if (!(lambda(i) > floor)) {
        ++r.degenerate_directions;
        int dominant = 0;
        v.cwiseAbs().maxCoeff(&dominant);
        r.degenerate += (r.degenerate.empty() ? "" : ", ") + std::string(kDirection[dominant]);
        continue;
      }
      step -= (v.dot(g) / lambda(i)) * v;
    }
    const Eigen::Vector3d omega = step.head<3>() / radius;
    const Eigen::Vector3d t = step.tail<3>();
    Eigen::Isometry3d delta = Eigen::Isometry3d::Identity();
    if (omega.norm() > 0)
      delta.linear() = Eigen::AngleAxisd(omega.norm(), omega.normalized()).toRotationMatrix();
    delta.translation() = c + t - delta.linear() * c;
    r.T_target_source = delta * r.T_target_source;
    if (t.norm() < o.converged_m && omega.norm() * radius < o.converged_m) {
      r.converged = true;
      break;
    }
  }
  if (r.iterations > o.max_iterations) r.iterations = o.max_iterations;
  return r;
}

}  // namespace strata::ingest
