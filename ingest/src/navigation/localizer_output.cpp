// LocalizationResult, and the trajectory and report outputs of localize.
#include <charconv>
#include <cstdio>
#include <cstring>
#include <fstream>
#include <nlohmann/json.hpp>

#include "strata/ingest/localizer.h"

namespace strata::ingest {

bool LocalizationResult::At(double t_s, PoseWithCov& out) const {
  if (nodes.empty() || t_s < nodes.front().t || t_s > nodes.back().t) return false;
  auto it = std::lower_bound(nodes.begin(), nodes.end(), t_s,
                             [](const PoseWithCov& n, double t) { return n.t < t; });
  if (it == nodes.begin() || it->t == t_s) {
    out = *it;
    out.t = t_s;
    return true;
  }
  const PoseWithCov& b = *it;
  const PoseWithCov& a = *(it - 1);
  const double u = (t_s - a.t) / (b.t - a.t);
  out.t = t_s;
  out.pose.p_map = (1 - u) * a.pose.p_map + u * b.pose.p_map;
  out.pose.q_map_body = a.pose.q_map_body.slerp(u, b.pose.q_map_body).normalized();
  out.cov = (1 - u) * a.cov + u * b.cov;
  return true;
}

PoseTrajectory LocalizationResult::Trajectory() const {
  std::vector<double> t;
  std::vector<Pose> p;
  for (const PoseWithCov& n : nodes) {
    if (!t.empty() && n.t <= t.back()) continue;
    t.push_back(n.t);
    p.push_back(n.pose);
  }
  return PoseTrajectory(std::move(t), std::move(p));
}

Result<void> WritePosesTum(const std::vector<PoseWithCov>& poses, const std::string& tum_path,
                           const std::string& cov_path) {
  std::ofstream tum(tum_path);
  if (!tum) return MakeError(ErrorCode::kIo, "cannot write " + tum_path);
  std::ofstream cov;
  if (!cov_path.empty()) {
    cov.open(cov_path);
    if (!cov) return MakeError(ErrorCode::kIo, "cannot write " + cov_path);
  }
  char line[1024];
  for (const PoseWithCov& p : poses) {
    tum << TumLine(p.t, p.pose.p_map, p.pose.q_map_body);
    if (cov.is_open()) {
      // to_chars: the sidecar has 36 numbers a line; printf would dominate the run.
      char* w = line + std::snprintf(line, sizeof line, "{\"t\":%.6f,\"cov\":[", p.t);
      for (int i = 0; i < 36; ++i) {
        if (i) *w++ = ',';
        w = std::to_chars(w, line + sizeof line - 4, p.cov(i / 6, i % 6),
                          std::chars_format::scientific, 6)
                .ptr;
      }
      std::memcpy(w, "]}\n", 3);
      cov.write(line, w + 3 - line);
    }
  }
  tum.close();
  if (!tum) return MakeError(ErrorCode::kIo, "write failed: " + tum_path);
  if (cov.is_open()) {
    cov.close();
    if (!cov) return MakeError(ErrorCode::kIo, "write failed: " + cov_path);
  }
  return {};
}

std::string ReportJson(const LocalizerReport& r) {
  using nlohmann::json;
  auto vec = [](const Eigen::VectorXd& v) {
    json a = json::array();
    for (int i = 0; i < v.size(); ++i) a.push_back(v(i));
    return a;
  };
  json j;
  j["span_s"] = {r.t0, r.t1};
  j["imu_samples"] = r.imu_samples;
  j["imu_gaps"] = r.imu_gaps;
  j["out_of_order_records"] = r.out_of_order;
  j["initialization"] = {{"roll_deg", r.init_roll_rad * 180 / M_PI},
                         {"pitch_deg", r.init_pitch_rad * 180 / M_PI},
                         {"heading_deg", r.init_heading_rad * 180 / M_PI},
                         {"heading_source", r.heading_source},
                         {"hard_iron_ut", vec(r.hard_iron_ut)},
                         {"declination_deg", r.declination_rad * 180 / M_PI}};
  j["environment"] = {{"gravity_mps2", r.gravity_mps2},
                      {"water_density_kgpm3", r.water_density_kgpm3}};
  j["final_bias"] = {{"accel_mps2", vec(r.accel_bias_mps2)},
                     {"gyro_deg_per_h", vec(r.gyro_bias_radps * 180 / M_PI * 3600)}};
  j["smoothed"] = r.smoothed;
  j["nodes"] = r.nodes;
  j["seconds"] = r.seconds;
  json s = json::object();
  for (const auto& [name, rep] : r.sensors) {
    json g = json::array();
    for (const auto& [a, b] : rep.gaps) g.push_back({a, b});
    s[name] = {{"records", rep.records},
               {"accepted", rep.accepted},
               {"rejected", rep.rejected},
               {"unusable", rep.unusable},
               {"dof", rep.dof},
               {"nis_mean", rep.nis_mean},
               {"innovation_rms", vec(rep.innovation_rms)},
               {"gaps_s", g}};
  }
  j["sensors"] = s;
  return j.dump(2);
}

}  // namespace strata::ingest
