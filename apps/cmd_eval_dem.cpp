// `strata eval dem`: DEM grids against the simulator's true terrain, on the same cells.
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <memory>
#include <nlohmann/json.hpp>
#include <string>
#include <vector>

#include "commands.h"
#include "strata/mapping/dem_evaluation.h"
#include "strata/mapping/site_frame.h"
#include "strata/sim/truth_io.h"

namespace strata::apps {
namespace {

namespace fs = std::filesystem;

struct DemEvalOptions {
  std::vector<std::string> dems;
  std::string truth_dir, terrain = "terrain_local.tif";
  bool json = false;
};

/// The site's origin in `dir`/site.json (the simulator's truth).
mapping::Geodetic ReadSiteOrigin(const fs::path& dir) {
  nlohmann::json site;
  {
    std::ifstream f(dir / "site.json");
    if (!f) throw DataError("cannot read " + (dir / "site.json").string());
    try {
      site = nlohmann::json::parse(f);
    } catch (const nlohmann::json::exception& e) {
      throw DataError((dir / "site.json").string() + ": " + e.what());
    }
  }
  const auto& og = site.value("origin", nlohmann::json::object());
  if (!og.contains("lat_deg") || !og.contains("lon_deg") || !og.contains("h_m"))
    throw DataError((dir / "site.json").string() + ": no origin {lat_deg, lon_deg, h_m}");
  return {og["lat_deg"].get<double>(), og["lon_deg"].get<double>(), og["h_m"].get<double>()};
}

void PrintJson(const std::string& terrain_path, const mapping::DemEvaluation& r) {
  nlohmann::ordered_json j = {{"truth", terrain_path},
                              {"crs", r.crs},
                              {"cell_m", r.cell_m},
                              {"width", r.width},
                              {"height", r.height},
                              {"compared_cells", r.compared_cells},
                              {"common_outside_truth", r.outside_truth},
                              {"dems", nlohmann::ordered_json::array()}};
  for (const auto& s : r.dems) {
    j["dems"].push_back({{"path", s.path},
                         {"valid_cells", s.valid_cells},
                         {"rms_m", s.rms_m},
                         {"mean_m", s.mean_m},
                         {"median_abs_m", s.median_abs_m},
                         {"p95_abs_m", s.p95_abs_m},
                         {"max_abs_m", s.max_abs_m},
                         {"over_0_5_m", s.over_half_m}});
  }
  std::printf("%s\n", j.dump(2).c_str());
}

void PrintText(const std::string& terrain_path, const mapping::DemEvaluation& r) {
  std::printf("truth %s; %d x %d cells of %.3f m in %s\n", terrain_path.c_str(), r.width, r.height,
              r.cell_m, r.crs.c_str());
  std::printf("compared on %llu cells every DEM has and the truth covers (%llu outside it)\n",
              (unsigned long long)r.compared_cells, (unsigned long long)r.outside_truth);
  std::printf("%-40s %12s %9s %9s %9s %9s %9s %8s\n", "dem", "valid cells", "RMS m", "mean m",
              "median m", "p95 m", "max m", ">0.5 m");
  for (const auto& s : r.dems) {
    std::printf("%-40s %12llu %9.4f %9.4f %9.4f %9.4f %9.3f %8llu\n", s.path.c_str(),
                (unsigned long long)s.valid_cells, s.rms_m, s.mean_m, s.median_abs_m, s.p95_abs_m,
                s.max_abs_m, (unsigned long long)s.over_half_m);
  }
}

void RunDemEval(const DemEvalOptions& o) {
  const fs::path dir(o.truth_dir);
  const mapping::Geodetic origin = ReadSiteOrigin(dir);
  const mapping::SiteFrame frame(origin);
  const std::string terrain_path = (dir / o.terrain).string();
  const auto truth = Unwrap(sim::ReadTerrainLocal(terrain_path));
  mapping::DemTruth dem_truth{truth.x0(), truth.y0(), truth.cell(), truth.nx(), truth.ny(), {}};
  dem_truth.height = [&truth](double x_m, double y_m) { return truth.Height(x_m, y_m); };
  const auto report = Unwrap(mapping::EvaluateDems(o.dems, dem_truth, frame));
  if (o.json)
    PrintJson(terrain_path, report);
  else
    PrintText(terrain_path, report);
}

}  // namespace

void AddDemEvalCommand(CLI::App* eval) {
  auto o = std::make_shared<DemEvalOptions>();
  auto* cmd = eval->add_subcommand(
      "dem",
      "DEM grids (GeoTIFF or any GDAL raster, band 1, on one grid) against the simulator's\n"
      "true terrain, over the cells every DEM has and the truth covers: each cell centre\n"
      "through WGS84 into the site's map frame, the truth's bilinear height there; RMS,\n"
      "mean (DEM - truth), median, p95 and max of |error| per DEM. A DEM without a CRS is\n"
      "taken to be in the others' CRS.");
  cmd->add_option("DEM", o->dems, "DEM files (e.g. strata export dem's COG)")
      ->required()
      ->check(CLI::ExistingFile);
  cmd->add_option("--truth", o->truth_dir,
                  "the simulator's truth directory (site.json, terrain_local.tif)")
      ->required()
      ->check(CLI::ExistingDirectory);
  cmd->add_option("--terrain", o->terrain, "the true terrain in it (local grid)")
      ->capture_default_str();
  cmd->add_flag("--json", o->json, "print the report as one JSON object");
  cmd->callback([o] { RunDemEval(*o); });
}

}  // namespace strata::apps
