// `strata slam`: drift correction of a survey trajectory (ingest/slam.h).
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <memory>

#include "commands.h"
#include "strata/ingest/slam.h"

namespace strata::apps {

void RegisterSlamCommand(CLI::App& app) {
  struct Args {
    std::string log, poses, out, report, cov;
    ingest::SlamOptions o;
    bool no_boresight = false, boresight = true;  // --boresight: the default, kept
  };
  auto a = std::make_shared<Args>();
  auto* cmd = app.add_subcommand(
      "slam",
      "Drift correction by continuous-time semi-rigid SLAM: the trajectory deformed smoothly "
      "(a correction per node, interpolated in between) so that overlapping passes agree, "
      "anchored by the trajectory's covariance (IN.cov.jsonl beside it, if present)");
  cmd->add_option("log", a->log, "vehicle log (.slog)")->required();
  cmd->add_option("--poses", a->poses, "input trajectory (TUM), e.g. strata localize's")
      ->required();
  cmd->add_option("--out", a->out, "corrected trajectory (TUM), at the input's times")->required();
  cmd->add_option("--report", a->report, "write the report as JSON");
  cmd->add_option("--cov", a->cov, "covariance sidecar (default: IN.cov.jsonl if it exists)");
  cmd->add_option("--node-spacing", a->o.node_spacing_s, "seconds between nodes")
      ->check(CLI::Range(0.1, 600.0))
      ->capture_default_str();
  cmd->add_option("--voxel", a->o.voxel_m, "per-pass subsampling, metres")
      ->check(CLI::Range(0.02, 10.0))
      ->capture_default_str();
  cmd->add_option("--max-dist", a->o.max_corr_dist_m, "correspondence distance, metres")
      ->check(CLI::Range(0.01, 100.0))
      ->capture_default_str();
  cmd->add_option("--iterations", a->o.iterations, "at most")
      ->check(CLI::Range(1, 100))
      ->capture_default_str();
  cmd->add_option("--odo-sigma", a->o.odo_sigma_pos_m, "odometry prior per node step, metres")
      ->check(CLI::PositiveNumber)
      ->capture_default_str();
  cmd->add_option("--prior-sigma", a->o.default_sigma.pos_m(0),
                  "absolute prior without a covariance sidecar, metres")
      ->check(CLI::PositiveNumber)
      ->capture_default_str();
  cmd->add_option("--prior-sigma-rot", a->o.default_sigma.rot_rad(0),
                  "absolute prior without a covariance sidecar, radians")
      ->check(CLI::PositiveNumber)
      ->capture_default_str();
  cmd->add_option("--point-sigma", a->o.point_sigma_m, "of a point-to-plane residual, metres")
      ->check(CLI::PositiveNumber)
      ->capture_default_str();
  cmd->add_option("--huber", a->o.huber_m,
                  "least Huber threshold, metres (per pass pair: at least 1.345 robust sigmas)")
      ->check(CLI::PositiveNumber)
      ->capture_default_str();
  // On by default: a survey's sonar is bolted on, so one mount for it holds, and on
  // surveys without a mount error the estimate is a few hundredths of a degree and moves
  // the APE by under 1 mm; without it, a mount error bends the trajectory (BENCHMARKS.md).
  cmd->add_flag("--no-boresight", a->no_boresight,
                "keep the multibeam's mounting as the header has it; by default one rotation of "
                "it is estimated for the survey (a patch test), reported in degrees about body "
                "x, y, z for ingest --boresight");
  cmd->add_flag("--boresight", a->boresight, "the default (kept for older scripts)")
      ->excludes("--no-boresight");
  cmd->callback([a] {
    a->o.estimate_boresight = !a->no_boresight;
    a->o.default_sigma.pos_m.setConstant(a->o.default_sigma.pos_m(0));
    a->o.default_sigma.rot_rad.setConstant(a->o.default_sigma.rot_rad(0));
    const auto poses = Unwrap(ingest::PoseTrajectory::ReadTum(a->poses));
    std::string cov = a->cov;
    if (cov.empty()) {
      std::string base = a->poses;
      if (base.size() > 4 && base.substr(base.size() - 4) == ".tum") base.resize(base.size() - 4);
      if (std::filesystem::exists(base + ".cov.jsonl")) cov = base + ".cov.jsonl";
    }
    if (!cov.empty()) a->o.prior_sigmas = Unwrap(ingest::ReadCovSigmas(cov));
    std::ofstream f(a->out);  // before the run: a bad path fails fast
    if (!f) throw DataError("cannot write " + a->out);
    const auto r = Unwrap(ingest::CorrectDrift(a->log, poses, a->o));
    for (size_t i = 0; i < r.trajectory.size(); ++i) {
      const auto& p = r.trajectory.poses()[i];
      f << ingest::TumLine(r.trajectory.times()[i], p.p_map, p.q_map_body);
    }
    f.close();
    if (!f) throw DataError("cannot write " + a->out);
    if (!a->report.empty()) {
      std::ofstream rf(a->report);
      rf << ingest::SlamReportJson(r.report) << "\n";
      if (!rf) throw DataError("cannot write " + a->report);
    }
    const auto& rep = r.report;
    std::printf("%zu poses -> %s; %zu nodes, %zu passes, %llu of %llu soundings used\n",
                r.trajectory.size(), a->out.c_str(), rep.nodes, rep.passes_used,
                static_cast<unsigned long long>(rep.points_subsampled),
                static_cast<unsigned long long>(rep.points));
    std::printf("prior         %s\n", cov.empty() ? "default sigmas" : cov.c_str());
    for (size_t i = 0; i < rep.iterations.size(); ++i) {
      const auto& it = rep.iterations[i];
      std::printf(
          "iteration %2zu  %8llu correspondences (%llu outliers), rms %.4f m, median %.4f m, "
          "update %.4f m %.4f "
          "deg\n",
          i + 1, static_cast<unsigned long long>(it.correspondences),
          static_cast<unsigned long long>(it.outliers), it.residual_rms_m, it.residual_median_m,
          it.max_update_pos_m, it.max_update_rot_rad * 57.29577951308232);
    }
    std::printf("correction    max %.3f m, %.3f deg\n", rep.max_correction_pos_m,
                rep.max_correction_rot_rad * 57.29577951308232);
    if (rep.boresight_estimated)
      std::printf("boresight     %.4f,%.4f,%.4f deg (body x, y, z)\n",
                  rep.boresight_rad.x() * 57.29577951308232,
                  rep.boresight_rad.y() * 57.29577951308232,
                  rep.boresight_rad.z() * 57.29577951308232);
    if (rep.consistency_evaluated)
      std::printf("consistency   rms %.4f m -> %.4f m (median |d| %.4f -> %.4f m)\n",
                  rep.consistency_before.rms_m, rep.consistency_after.rms_m,
                  rep.consistency_before.median_abs_m, rep.consistency_after.median_abs_m);
    std::printf("seconds       %.1f\n", rep.seconds);
  });
}

}  // namespace strata::apps
