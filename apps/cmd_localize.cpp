// strata localize
#include <cmath>
#include <cstdio>
#include <fstream>

#include "commands.h"
#include "progress.h"
#include "strata/ingest/localizer.h"

namespace strata::apps {
namespace {

struct LocalizeArgs {
  std::string log, out, report, fixes, at = "20";
  std::vector<std::string> gate_for;  // SOURCE=P
  bool no_smooth = false;
  ingest::LocalizerOptions o;
};

void RunLocalize(LocalizeArgs& a) {
  a.o.smooth = !a.no_smooth;
  for (const std::string& g : a.gate_for) {
    const auto eq = g.find('=');
    double p = 0;
    try {
      if (eq != std::string::npos) p = std::stod(g.substr(eq + 1));
    } catch (...) {
    }
    if (eq == std::string::npos || eq == 0 || !(p > 0.5 && p < 1))
      throw CLI::ValidationError("--gate-for", "expected SOURCE=P with 0.5 < P < 1, got " + g);
    a.o.gate_probability_by_source[g.substr(0, eq)] = p;
  }
  ingest::LocalizationResult r;
  {
    Progress progress = Progress::Fraction("localizing " + a.log);
    r = Unwrap(ingest::LocalizeLog(a.log, a.o, [&](double f) { progress.UpdateFraction(f); }));
  }
  // Output times: the scan timestamps, the filter's nodes, or a fixed-rate grid on
  // multiples of 1 / rate of UTC seconds.
  std::vector<ingest::PoseWithCov> out;
  auto emit = [&](double t) {
    ingest::PoseWithCov p;
    if (r.At(t, p)) out.push_back(p);
  };
  if (a.at == "scans") {
    for (double t : r.scan_times)
      if (out.empty() || t > out.back().t) emit(t);
  } else if (a.at == "nodes") {
    out = r.nodes;
  } else {
    double rate = 0;
    try {
      rate = std::stod(a.at);
    } catch (...) {
    }
    if (!(rate > 0 && rate <= 1000))
      throw CLI::ValidationError("--at", "expected 'scans', 'nodes' or a rate in Hz, got " + a.at);
    if (!r.nodes.empty()) {
      const double t0 = std::ceil(r.nodes.front().t * rate), t1 = r.nodes.back().t * rate;
      for (double k = t0; k <= t1; k += 1) emit(k / rate);
    }
  }
  std::string cov = a.out;
  if (cov.size() > 4 && cov.substr(cov.size() - 4) == ".tum") cov.resize(cov.size() - 4);
  cov += ".cov.jsonl";
  Unwrap(ingest::WritePosesTum(out, a.out, cov));
  if (!a.fixes.empty()) Unwrap(ingest::WritePosesTum(r.fixes, a.fixes, ""));
  const auto& rep = r.report;
  if (!a.report.empty()) {
    std::ofstream f(a.report);
    f << ingest::ReportJson(rep) << "\n";
    if (!f) throw DataError("cannot write " + a.report);
  }
  std::printf("%zu poses %s -> %s (covariance: %s)\n", out.size(),
              rep.smoothed ? "smoothed" : "filtered", a.out.c_str(), cov.c_str());
  std::printf("heading from %s; %.1f s of data in %.2f s\n", rep.heading_source.c_str(),
              rep.t1 - rep.t0, rep.seconds);
  std::printf("%-16s %9s %9s %9s %9s %8s\n", "sensor", "records", "accepted", "rejected",
              "unusable", "NIS/dof");
  for (const auto& [name, s] : rep.sensors) {
    if (s.accepted + s.rejected == 0 && s.unusable == 0) continue;
    std::printf("%-16s %9llu %9llu %9llu %9llu %8.2f\n", name.c_str(),
                (unsigned long long)s.records, (unsigned long long)s.accepted,
                (unsigned long long)s.rejected, (unsigned long long)s.unusable,
                s.dof ? s.nis_mean / s.dof : 0.0);
    for (const auto& [g0, g1] : s.gaps)
      if (g1 - g0 > 20) std::printf("  gap %.1f s at %.1f\n", g1 - g0, g0 - rep.t0);
  }
  if (rep.out_of_order)
    std::printf("%llu records were out of order (sorted by time before filtering)\n",
                (unsigned long long)rep.out_of_order);
}

}  // namespace

void RegisterLocalizeCommand(CLI::App& app) {
  auto a = std::make_shared<LocalizeArgs>();
  auto* c = app.add_subcommand(
      "localize",
      "Fuse a log's navigation records (IMU, DVL, USBL, pressure, GNSS) into body poses.\n"
      "A 15-state error-state Kalman filter with chi-square gating, then a backward\n"
      "(RTS) smoother. Writes TRAJ.tum (t x y z qx qy qz qw = T_map_body, map ENU) and\n"
      "the covariance sidecar TRAJ.cov.jsonl (6x6 [x y z rx ry rz] per line).");
  c->add_option("log", a->log, "vehicle log (.slog)")->required()->check(CLI::ExistingFile);
  c->add_option("--out", a->out, "trajectory to write (.tum)")->required();
  c->add_option("--report", a->report,
                "JSON report: per-sensor acceptance, innovation statistics, gaps");
  c->add_option("--at", a->at,
                "output times: 'scans' (every scan record), 'nodes' (the filter's), or a rate "
                "in Hz")
      ->capture_default_str();
  c->add_option("--fixes", a->fixes,
                "also write the raw position fixes (USBL, GNSS) as body-origin TUM poses");
  c->add_flag("--no-smooth", a->no_smooth, "forward filter only (what a live system has)");
  c->add_option("--align-s", a->o.align_s,
                "the vehicle holds still for this long at the start (static alignment)")
      ->capture_default_str();
  c->add_option("--declination-deg", a->o.declination_deg,
                "magnetic declination (default: the log header's, else 0)");
  c->add_option("--water-density", a->o.water_density_kgpm3,
                "kg/m^3 for pressure depth (default: the log header's, else 1000)");
  c->add_option("--atmosphere-pa", a->o.atmosphere_pa, "air pressure at the surface")
      ->capture_default_str();
  c->add_option(
      "--gravity", a->o.gravity_mps2,
      "m/s^2 (default: the log header's, else WGS84 normal gravity at the site latitude)");
  c->add_option("--gate", a->o.gate_probability, "chi-square gate probability of every update")
      ->capture_default_str();
  c->add_option("--gate-for", a->gate_for,
                "per-sensor gate probability, SOURCE=P (e.g. usbl=0.999); repeatable")
      ->delimiter(',');
  c->callback([a] { RunLocalize(*a); });
}

}  // namespace strata::apps
