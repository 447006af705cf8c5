// strata simulate
#include <cstdio>
#include <memory>

#include "commands.h"
#include "progress.h"
#include "strata/sim/simulator.h"

namespace strata::apps {
namespace {

struct SimulateOptions {
  std::string scenario, terrain, out, base, misalign;
  uint64_t seed = 1;
  double duration_s = 0, ssp_offset_mps = 0, water_level_m = 0, usbl_outage_s = 0;
  double gnss_outage_s = -1;  // < 0: the scenario's
  bool noiseless = false, acoustic_image = false;
};

void RunSimulate(const SimulateOptions& o) {
  sim::SimOptions config;
  if (!sim::ScenarioConfig(o.scenario, config)) {
    throw CLI::ValidationError(
        "--scenario", "unknown scenario '" + o.scenario + "' (small, bejanca, hrov, excavation)");
  }
  config.seed = o.seed;
  config.duration_s = o.duration_s;
  config.terrain_path = o.terrain;
  config.noiseless = o.noiseless;
  config.water.ssp_logged_offset_mps = o.ssp_offset_mps;
  config.water_level_m = o.water_level_m;
  if (o.usbl_outage_s > 0) config.usbl_outage_s = o.usbl_outage_s;
  if (o.gnss_outage_s >= 0) config.gnss_outage_s = o.gnss_outage_s;
  config.mbes.acoustic_image = o.acoustic_image;
  if (!o.misalign.empty()) {
    if (std::sscanf(o.misalign.c_str(), "%lf,%lf", &config.misalign_deg, &config.misalign_m) != 2) {
      throw CLI::ValidationError("--misalign", "expected DEG,M, got '" + o.misalign + "'");
    }
  }
  sim::SimSummary summary;
  {
    Progress progress = Progress::Fraction("simulating " + o.scenario);
    summary =
        Unwrap(sim::Simulate(config, o.out, o.base, [&](double f) { progress.UpdateFraction(f); }));
  }
  for (const auto& log : summary.logs) std::printf("wrote %s\n", log.c_str());
  std::printf("%llu records, %llu pings, %.0f m of trajectory, %.1f s of data",
              static_cast<unsigned long long>(summary.records),
              static_cast<unsigned long long>(summary.pings), summary.path_length_m,
              summary.duration_s);
  if (summary.removed_volume_m3 > 0) std::printf(", %.2f m^3 excavated", summary.removed_volume_m3);
  std::printf("\ntruth in %s/truth/\n", o.out.c_str());
}

}  // namespace

void RegisterSimulateCommand(CLI::App& app) {
  auto o = std::make_shared<SimulateOptions>();
  auto* cmd = app.add_subcommand(
      "simulate", "Simulate a survey of a submerged pit mine: vehicle log(s) plus ground truth");
  cmd->add_option("--scenario", o->scenario, "small | bejanca | hrov | excavation")->required();
  cmd->add_option("--out,-o", o->out, "output directory")->required();
  cmd->add_option("--seed", o->seed, "random seed (same seed, same bytes)")->capture_default_str();
  cmd->add_option("--duration", o->duration_s,
                  "stop after this many seconds (default: whole mission)")
      ->check(CLI::NonNegativeNumber);
  cmd->add_option("--terrain", o->terrain, "DEM GeoTIFF to use as the site instead of the pit")
      ->check(CLI::ExistingFile);
  cmd->add_option("--base", o->base, "an earlier simulation whose site (and digs) to survey again")
      ->check(CLI::ExistingDirectory);
  cmd->add_option("--misalign", o->misalign,
                  "DEG,M: make the header's multibeam mount wrong by that much");
  cmd->add_option("--ssp-offset", o->ssp_offset_mps,
                  "error of the logged sound speed profile, m/s");
  cmd->add_option("--water-level", o->water_level_m, "water surface above the site datum, m");
  cmd->add_flag("--acoustic-image", o->acoustic_image,
                "pings carry beams x range bins of intensity instead of detections (large)");
  cmd->add_option("--usbl-outage", o->usbl_outage_s,
                  "hrov: no USBL fixes for this many seconds in the middle of the mission");
  cmd->add_option("--gnss-outage", o->gnss_outage_s,
                  "surface vehicle: no GNSS fixes for this many seconds, centred on the middle "
                  "line (bejanca: 90; 0 = none)")
      ->check(CLI::NonNegativeNumber);
  cmd->add_flag("--noiseless", o->noiseless, "turn every sensor error off (for tests)");
  cmd->callback([o] { RunSimulate(*o); });
}

}  // namespace strata::apps
