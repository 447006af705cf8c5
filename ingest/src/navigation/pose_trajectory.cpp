#include "strata/ingest/pose_trajectory.h"

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <fstream>
#include <sstream>
#include <stdexcept>

namespace strata::ingest {

PoseTrajectory::PoseTrajectory(std::vector<double> t_s, std::vector<Pose> poses)
    : t_(std::move(t_s)), poses_(std::move(poses)) {
  if (t_.size() != poses_.size())
    throw std::invalid_argument("trajectory: times and poses differ in count");
  for (size_t i = 1; i < t_.size(); ++i) {
    if (!(t_[i] > t_[i - 1]))
      throw std::invalid_argument("trajectory: times not increasing at " + std::to_string(i));
  }
}

std::string TumLine(double t, const Eigen::Vector3d& p, const Eigen::Quaterniond& q) {
  const auto format = [&](char* out, size_t size) {
    return std::snprintf(out, size, "%.6f %.6f %.6f %.6f %.9f %.9f %.9f %.9f\n", t, p.x(), p.y(),
                         p.z(), q.x(), q.y(), q.z(), q.w());
  };
  char buf[256];
  const int n = format(buf, sizeof buf);
  if (n < 0) return {};
  if (size_t(n) < sizeof buf) return std::string(buf, size_t(n));
  std::string line(size_t(n), '\0');  // absurd numbers: a longer line, still whole
  format(line.data(), line.size() + 1);
  return line;
}

Result<PoseTrajectory> PoseTrajectory::ReadTum(const std::string& path) {
  std::ifstream in(path);
  if (!in) return MakeError(ErrorCode::kIo, "cannot open trajectory '" + path + "'");
  std::vector<double> t;
  std::vector<Pose> poses;
  std::string line;
  for (size_t n = 1; std::getline(in, line); ++n) {
    const auto first = line.find_first_not_of(" \t\r");
    if (first == std::string::npos || line[first] == '#') continue;
    std::istringstream ls(line);
    double v[8];
    for (double& x : v) ls >> x;
    const std::string where = path + ":" + std::to_string(n);
    if (!ls || !std::all_of(v, v + 8, [](double x) { return std::isfinite(x); })) {
      return MakeError(ErrorCode::kInvalidArgument,
                       where + ": expected 8 finite numbers 't x y z qx qy qz qw'");
    }
    Eigen::Quaterniond q(v[7], v[4], v[5], v[6]);
    if (std::fabs(q.norm() - 1.0) > 1e-3) {
      return MakeError(ErrorCode::kInvalidArgument,
                       where + ": quaternion is not unit (norm " + std::to_string(q.norm()) + ")");
    }
    if (!t.empty() && !(v[0] > t.back())) {
      return MakeError(ErrorCode::kInvalidArgument, where + ": time does not increase");
    }
    t.push_back(v[0]);
    poses.push_back({{v[1], v[2], v[3]}, q.normalized()});
  }
  if (t.empty()) return MakeError(ErrorCode::kInvalidArgument, path + ": no poses");
  return PoseTrajectory(std::move(t), std::move(poses));
}

std::optional<Pose> PoseTrajectory::At(double t, double max_gap_s) const {
  if (t_.empty() || t < t_.front() || t > t_.back()) return std::nullopt;
  const size_t k = std::upper_bound(t_.begin(), t_.end(), t) - t_.begin();
  if (k == t_.size()) return poses_.back();
  const size_t j = k - 1;
  if (t_[k] - t_[j] > max_gap_s) return std::nullopt;
  const double f = (t - t_[j]) / (t_[k] - t_[j]);
  return Pose{poses_[j].p_map + f * (poses_[k].p_map - poses_[j].p_map),
              poses_[j].q_map_body.slerp(f, poses_[k].q_map_body)};
}

}  // namespace strata::ingest
