#include "strata/sim/simulator.h"

#include <algorithm>
#include <cmath>
#include <filesystem>
#include <fstream>
#include <nlohmann/json.hpp>

#include "site_json.h"
#include "strata/mapping/frames.h"
#include "strata/sim/truth_io.h"
#include "survey.h"

namespace strata::sim {
namespace {

namespace fs = std::filesystem;
using nlohmann::json;

constexpr double kPitMarginM = 25;  // flat shore around the pit in the terrain grid
constexpr double kGridCellM = 0.25;

Result<Site> MakeSite(const SimOptions& c, const std::string& base_dir) {
  Site s;
  if (!base_dir.empty()) {
    const fs::path truth = fs::path(base_dir) / "truth";
    std::ifstream in(truth / "site.json");
    if (!in)
      return MakeError(ErrorCode::kInvalidArgument, "--base " + base_dir + ": no truth/site.json");
    json j;
    try {
      j = json::parse(in);
      s.frame = mapping::SiteFrame(
          {j.at("origin").at("lat_deg"), j.at("origin").at("lon_deg"), j.at("origin").at("h_m")});
      s.pit_length_m = j.at("pit").at("length_m");
      s.pit_width_m = j.at("pit").at("width_m");
      s.pit_depth_m = j.at("pit").at("depth_m");
      s.water_level_m = j.at("water_level_m");
      s.not_before_s = j.at("end_time_s").get<double>() + 86400;
      s.terrain_source = "base " + base_dir;
      // Older truth directories have no site_name: theirs was "sim-" and the scenario.
      s.name = j.contains("site_name") ? j.at("site_name").get<std::string>()
                                       : "sim-" + j.at("scenario").get<std::string>();
      auto grid = ReadTerrainLocal((truth / j.at("terrain_current").get<std::string>()).string());
      if (!grid) return grid.error();
      s.terrain = std::move(*grid);
    } catch (const json::exception& e) {
      return MakeError(ErrorCode::kInvalidArgument,
                       "--base " + base_dir + ": truth/site.json: " + e.what());
    }
    return s;
  }
  s.frame = mapping::SiteFrame({c.origin_lat_deg, c.origin_lon_deg, c.origin_h_m});
  s.name = "sim-" + c.scenario;
  s.pit_length_m = c.pit_length_m;
  s.pit_width_m = c.pit_width_m;
  s.pit_depth_m = c.pit_depth_m;
  s.water_level_m = c.water_level_m;
  if (!c.terrain_path.empty()) {
    auto grid = LoadDemAsPit(c.terrain_path, c.pit_length_m + 2 * kPitMarginM,
                             c.pit_width_m + 2 * kPitMarginM, c.pit_depth_m, c.water_level_m - 2.0,
                             kGridCellM);
    if (!grid) return grid.error();
    s.terrain = std::move(*grid);
    s.terrain_source = "dem " + c.terrain_path;
  } else {
    PitOptions p;
    p.length_m = c.pit_length_m;
    p.width_m = c.pit_width_m;
    p.depth_m = c.pit_depth_m;
    p.benches = c.pit_benches;
    p.margin_m = kPitMarginM;
    p.cell_m = kGridCellM;
    p.boulders = c.pit_length_m > 60 ? 6 : 2;
    p.rim_elevation_m = c.water_level_m - 2.0;  // deep enough for the boat to turn outside
    p.max_elevation_m = c.water_level_m - 1.2;
    s.terrain = MakePit(p, c.seed);
    s.terrain_source = "parametric pit";
  }
  return s;
}

/// The dig between the surveys of `excavation`: a trench across the middle of the floor,
/// 2 m deep, cut into the site's terrain an hour after `t_first_end_s` and described in
/// `site_json["excavation"]`. Returns the volume removed.
double DigTrench(Site& site, double t_first_end_s, json& site_json) {
  Excavation e;
  e.path_m = {{-0.2 * site.pit_length_m, -0.05 * site.pit_width_m},
              {0.2 * site.pit_length_m, 0.05 * site.pit_width_m}};
  e.depth_m = 2.0;
  e.width_m = 3.0;
  e.side_slope = 1.0;
  const double removed_m3 = Excavate(site.terrain, e);
  site_json["excavation"] = {
      {"path_m", {{e.path_m[0].x(), e.path_m[0].y()}, {e.path_m[1].x(), e.path_m[1].y()}}},
      {"depth_m", e.depth_m},
      {"width_m", e.width_m},
      {"side_slope", e.side_slope},
      {"time_s", t_first_end_s + 3600},
      {"removed_volume_m3", removed_m3}};
  return removed_m3;
}

}  // namespace

Result<SimSummary> Simulate(const SimOptions& c, const std::string& out_dir,
                            const std::string& base_dir,
                            const std::function<void(double)>& progress) {
  if (std::string why; !c.IsValid(&why))
    return MakeError(ErrorCode::kInvalidArgument, "sim config: " + why);
  std::error_code ec;
  fs::create_directories(fs::path(out_dir) / "truth", ec);
  if (ec)
    return MakeError(ErrorCode::kIo, "cannot create '" + out_dir + "/truth': " + ec.message());
  auto site_r = MakeSite(c, base_dir);
  if (!site_r) return site_r.error();
  Site& site = *site_r;
  const fs::path truth = fs::path(out_dir) / "truth";
  const bool dig = c.scenario == "excavation";
  const double t_start = std::max(c.start_time_s, site.not_before_s);

  SimSummary summary;
  json surveys = json::array();
  TumWriter tum((truth / "trajectory.tum").string());
  auto run = [&](int survey, double t0, const std::string& name, double p0,
                 double p1) -> Result<SurveyResult> {
    const std::string path = (fs::path(out_dir) / name).string();
    auto r = RunSurvey(c, site, t0, path, tum, survey, [&](double f) {
      if (progress) progress(p0 + f * (p1 - p0));
    });
    if (!r) return r.error();
    summary.logs.push_back(path);
    summary.records += r->records;
    summary.pings += r->pings;
    summary.path_length_m += r->path_length_m;
    summary.duration_s += r->t1 - r->t0;
    json s = {{"log", name},           {"start_time_s", r->t0},
              {"end_time_s", r->t1},   {"path_length_m", r->path_length_m},
              {"records", r->records}, {"pings", r->pings}};
    if (r->outage1 > r->outage0)
      s[c.vehicle == "hrov" ? "usbl_outage_s" : "gnss_outage_s"] = {r->outage0, r->outage1};
    surveys.push_back(s);
    return r;
  };

  json site_json;
  std::string current;
  if (!dig) {
    auto r = run(1, t_start, "survey.slog", 0.0, 1.0);
    if (!r) return r.error();
    auto w = WriteTerrainFiles(site.terrain, site.frame, truth.string(), "", kGridCellM);
    if (!w) return w.error();
    current = *w;
    site_json["end_time_s"] = r->t1;
  } else {
    auto r1 = run(1, t_start, "survey_1.slog", 0.0, 0.5);
    if (!r1) return r1.error();
    if (auto w = WriteTerrainFiles(site.terrain, site.frame, truth.string(), "_before", kGridCellM);
        !w)
      return w.error();
    summary.removed_volume_m3 = DigTrench(site, r1->t1, site_json);
    auto r2 = run(2, r1->t1 + 86400, "survey_2.slog", 0.5, 1.0);
    if (!r2) return r2.error();
    auto w = WriteTerrainFiles(site.terrain, site.frame, truth.string(), "_after", kGridCellM);
    if (!w) return w.error();
    current = *w;
    site_json["end_time_s"] = r2->t1;
  }
  if (auto cl = tum.Close(); !cl) return cl.error();

  site_json.update(SiteJson(c, site.frame, site.water_level_m,
                            {site.pit_length_m, site.pit_width_m, site.pit_depth_m}, site.terrain,
                            site.terrain_source));
  site_json["terrain_current"] = current;
  site_json["site_name"] = site.name;
  site_json["surveys"] = surveys;
  std::ofstream out(truth / "site.json");
  out << site_json.dump(2) << "\n";
  if (!out) return MakeError(ErrorCode::kIo, "cannot write " + (truth / "site.json").string());
  return summary;
}

}  // namespace strata::sim
