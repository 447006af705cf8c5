// The inputs and outputs of strata slam (ingest/slam.h): the covariance sidecar as prior
// sigmas, and the report as JSON.
#include <cmath>
#include <fstream>
#include <nlohmann/json.hpp>

#include "strata/ingest/slam.h"

namespace strata::ingest {

Result<std::vector<PoseSigma>> ReadCovSigmas(const std::string& path) {
  std::ifstream in(path);
  if (!in) return MakeError(ErrorCode::kIo, "cannot read " + path);
  std::vector<PoseSigma> out;
  std::string line;
  for (int n = 1; std::getline(in, line); ++n) {
    if (line.empty()) continue;
    auto bad = [&](const std::string& why) {
      return MakeError(ErrorCode::kInvalidArgument, path + ":" + std::to_string(n) + ": " + why);
    };
    const auto j = nlohmann::json::parse(line, nullptr, false);
    if (j.is_discarded() || !j.is_object() || !j.contains("t") || !j["t"].is_number() ||
        !j.contains("cov") || !j["cov"].is_array() || j["cov"].size() != 36)
      return bad("expected {\"t\": seconds, \"cov\": [36 numbers]}");
    PoseSigma s;
    s.t_s = j["t"].get<double>();
    for (int i = 0; i < 6; ++i) {
      const auto& v = j["cov"][static_cast<size_t>(7 * i)];
      if (!v.is_number()) return bad("a covariance entry is not a number");
      const double var = v.get<double>();
      if (!(var >= 0) || !std::isfinite(var)) return bad("a negative or non-finite variance");
      (i < 3 ? s.pos_m(i) : s.rot_rad(i - 3)) = std::sqrt(var);
    }
    if (!out.empty() && s.t_s < out.back().t_s) return bad("time going back");
    if (!out.empty() && s.t_s == out.back().t_s) continue;  // two scans at one time
    out.push_back(s);
  }
  if (out.empty()) return MakeError(ErrorCode::kInvalidArgument, path + ": no covariances");
  return out;
}

std::string SlamReportJson(const SlamReport& r) {
  using nlohmann::ordered_json;
  ordered_json its = ordered_json::array();
  for (const auto& i : r.iterations)
    its.push_back({{"correspondences", i.correspondences},
                   {"outliers", i.outliers},
                   {"residual_rms_m", i.residual_rms_m},
                   {"residual_median_m", i.residual_median_m},
                   {"max_update_pos_m", i.max_update_pos_m},
                   {"max_update_rot_deg", i.max_update_rot_rad * 180 / M_PI}});
  ordered_json j = {{"nodes", r.nodes},
                    {"passes_used", r.passes_used},
                    {"points", r.points},
                    {"points_subsampled", r.points_subsampled},
                    {"iterations", its},
                    {"max_correction_pos_m", r.max_correction_pos_m},
                    {"max_correction_rot_deg", r.max_correction_rot_rad * 180 / M_PI}};
  if (r.boresight_estimated)
    j["boresight_deg"] = {r.boresight_rad.x() * 180 / M_PI, r.boresight_rad.y() * 180 / M_PI,
                          r.boresight_rad.z() * 180 / M_PI};
  auto cons = [](const ConsistencyReport& c) {
    return ordered_json{{"rms_m", c.rms_m},
                        {"median_abs_m", c.median_abs_m},
                        {"p95_abs_m", c.p95_abs_m},
                        {"cells", c.cells},
                        {"pairs", c.pairs}};
  };
  if (r.consistency_evaluated) {
    j["consistency_before"] = cons(r.consistency_before);
    j["consistency_after"] = cons(r.consistency_after);
  }
  j["seconds"] = r.seconds;
  return j.dump(2);
}

}  // namespace strata::ingest
