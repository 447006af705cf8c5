// `strata eval consistency`: cross-pass consistency of a survey (ingest/consistency.h).
#include <cstdio>
#include <memory>
#include <nlohmann/json.hpp>

#include "commands.h"
#include "strata/ingest/consistency.h"

namespace strata::apps {

void AddConsistencyCommand(CLI::App* eval) {
  struct Args {
    std::string log, poses;
    ingest::ConsistencyOptions o;
    bool json = false;
    std::string boresight;
  };
  auto a = std::make_shared<Args>();
  auto* cmd = eval->add_subcommand(
      "consistency",
      "Cross-pass consistency of a survey: the trajectory split into passes at its turns, "
      "each pass's soundings fitted per cell with a plane, and the RMS of the height "
      "differences between passes that overlap, cell by cell (no ground truth needed)");
  cmd->add_option("log", a->log, "vehicle log (.slog)")->required();
  cmd->add_option("--poses", a->poses, "trajectory of the log (TUM), e.g. strata localize's")
      ->required();
  cmd->add_option("--cell", a->o.cell_m, "cell size, metres")
      ->check(CLI::Range(0.02, 100.0))
      ->capture_default_str();
  cmd->add_option("--turn", a->o.pass_turn_deg, "course change that ends a pass, degrees")
      ->check(CLI::Range(1.0, 179.0))
      ->capture_default_str();
  cmd->add_option("--min-pass", a->o.min_pass_length_m, "shorter passes are left out, metres")
      ->capture_default_str();
  cmd->add_option("--min-points", a->o.min_points, "soundings per pass and cell")
      ->check(CLI::Range(3, 100000))
      ->capture_default_str();
  cmd->add_option("--max-slope", a->o.max_slope, "steeper cells are left out (rise over run)")
      ->check(CLI::PositiveNumber)
      ->capture_default_str();
  cmd->add_flag("--json", a->json, "print the report as one JSON object");
  cmd->add_option("--boresight", a->boresight,
                  "X,Y,Z degrees: the multibeam's mounting corrected by this rotation (as "
                  "strata slam prints it)");
  cmd->callback([a] {
    if (!a->boresight.empty()) {
      const auto b = ParseBoresightDeg(a->boresight);
      a->o.prep.boresight_rad = {b[0], b[1], b[2]};
    }
    const auto poses = Unwrap(ingest::PoseTrajectory::ReadTum(a->poses));
    const auto r = Unwrap(ingest::EvaluateConsistency(a->log, poses, a->o));
    int used = 0;
    for (const auto& p : r.passes) used += p.used;
    if (a->json) {
      nlohmann::ordered_json passes = nlohmann::ordered_json::array();
      for (const auto& p : r.passes)
        passes.push_back({{"id", p.id},
                          {"t0_s", p.t0_s},
                          {"t1_s", p.t1_s},
                          {"length_m", p.length_m},
                          {"course_deg", p.course_deg},
                          {"used", p.used},
                          {"scans", p.scans},
                          {"points", p.points}});
      const nlohmann::ordered_json j = {{"rms_m", r.rms_m},
                                        {"median_abs_m", r.median_abs_m},
                                        {"p95_abs_m", r.p95_abs_m},
                                        {"cells", r.cells},
                                        {"pairs", r.pairs},
                                        {"steep_cells", r.steep_cells},
                                        {"overlap_area_m2", r.overlap_area_m2},
                                        {"cell_m", a->o.cell_m},
                                        {"passes", passes}};
      std::printf("%s\n", j.dump().c_str());
      return;
    }
    std::printf("passes        %d used of %zu (turns and passes under %.0f m left out)\n", used,
                r.passes.size(), a->o.min_pass_length_m);
    std::printf(
        "overlap       %llu cells of %.2f m (%.0f m^2), %llu pass pairs; %llu steep cells "
        "left out\n",
        static_cast<unsigned long long>(r.cells), a->o.cell_m, r.overlap_area_m2,
        static_cast<unsigned long long>(r.pairs), static_cast<unsigned long long>(r.steep_cells));
    std::printf("consistency   rms %.4f m, median |d| %.4f m, p95 |d| %.4f m\n", r.rms_m,
                r.median_abs_m, r.p95_abs_m);
  });
}

}  // namespace strata::apps
