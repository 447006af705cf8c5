// `strata export soundings`: the georeferenced soundings `strata ingest` integrates, as x y z
// in the site's projected CRS, for other gridding tools (bench/dem_vs_gmt.sh: GMT).
#include <cstdio>
#include <memory>
#include <string>
#include <vector>

#include "commands.h"
#include "strata/ingest/log_reader.h"
#include "strata/ingest/scan_loop.h"
#include "strata/mapping/site_frame.h"
#include "strata/mapping/sounding_projection.h"

namespace strata::apps {
namespace {

struct SoundingsOptions {
  std::string log, poses, out, crs, format = "xyz";
  bool skip_corrupt = false;
};

struct CloseFile {
  void operator()(std::FILE* f) const {
    if (f) std::fclose(f);
  }
};

void RunSoundings(const SoundingsOptions& o) {
  const auto poses = Unwrap(ingest::PoseTrajectory::ReadTum(o.poses));
  if (poses.size() == 0) throw DataError(o.poses + ": no poses");
  proto::LogHeader header;
  {
    auto reader = Unwrap(ingest::LogReader::Open(o.log, {.skip_corrupt = o.skip_corrupt}));
    header = reader->header();
  }
  const auto& site = header.site();
  const mapping::SiteFrame frame(
      {site.origin().lat_deg(), site.origin().lon_deg(), site.origin().height_m()});
  // The COG's CRS (strata export dem): the site's, and the same default for a site without one.
  const std::string crs = !o.crs.empty()                  ? o.crs
                          : !site.projected_crs().empty() ? site.projected_crs()
                                                          : "EPSG:32629";
  auto projection = Unwrap(mapping::SoundingProjection::Create(frame, crs));

  std::unique_ptr<std::FILE, CloseFile> f(std::fopen(o.out.c_str(), "wb"));
  if (!f) throw DataError("cannot create " + o.out);
  static char buffer[1 << 20];
  std::setvbuf(f.get(), buffer, _IOFBF, sizeof buffer);
  const bool binary = o.format == "bin";
  uint64_t n = 0;
  std::string transform_error;
  mapping::ProjectedPoints pts;
  std::vector<double> xyz;
  const auto summary = ingest::PrepareLogScans(
      o.log, poses,
      [&](const ingest::PreparedScan& scan) {
        const size_t m = scan.points_map.size();
        if (auto r = projection.Project(scan.points_map, pts); !r) {
          transform_error = r.error().message;
          return;
        }
        if (binary) {
          xyz.resize(3 * m);
          for (size_t i = 0; i < m; ++i)
            xyz[3 * i] = pts.x[i], xyz[3 * i + 1] = pts.y[i], xyz[3 * i + 2] = pts.z[i];
          std::fwrite(xyz.data(), sizeof(double), xyz.size(), f.get());
        } else {
          for (size_t i = 0; i < m; ++i)
            std::fprintf(f.get(), "%.3f %.3f %.3f\n", pts.x[i], pts.y[i], pts.z[i]);
        }
        n += m;
      },
      {}, o.skip_corrupt);
  const bool written = std::fclose(f.release()) == 0;
  auto fail = [&](const std::string& why) {
    std::remove(o.out.c_str());
    throw DataError(why);
  };
  if (!summary) fail(summary.error().message);
  if (!transform_error.empty()) fail(transform_error);
  if (!written) fail("cannot write " + o.out);
  const auto& s = summary->stats;
  if (s.scans == 0) fail(o.log + " has no scans");
  if (s.no_pose == s.scans) {
    char buf[256];
    std::snprintf(buf, sizeof buf, " (%.3f .. %.3f s)", poses.front_time(), poses.back_time());
    fail(o.poses + buf + " gives a pose to none of the " + std::to_string(s.scans) + " scans of " +
         o.log + ": not this log's trajectory?");
  }
  if (summary->duplicates)
    std::fprintf(stderr, "warning: %llu duplicated scan record(s) exported once\n",
                 (unsigned long long)summary->duplicates);
  if (s.no_pose)
    std::fprintf(stderr, "warning: %llu of %llu scans have no pose in %s and were left out\n",
                 (unsigned long long)s.no_pose, (unsigned long long)s.scans, o.poses.c_str());
  std::printf(
      "%llu soundings of %llu scans (%llu beams; dropped %llu no detection, %llu bad values, "
      "%llu range gate, %llu angle gate, %llu quality gate, %llu without a pose) in %s, heights "
      "above the site datum -> %s\n",
      (unsigned long long)n, (unsigned long long)s.scans, (unsigned long long)s.beams,
      (unsigned long long)s.no_detection, (unsigned long long)s.bad_value,
      (unsigned long long)s.range_gate, (unsigned long long)s.angle_gate,
      (unsigned long long)s.quality_gate, (unsigned long long)s.no_pose, crs.c_str(),
      o.out.c_str());
}

}  // namespace

void AddSoundingsCommand(CLI::App* exp) {
  auto o = std::make_shared<SoundingsOptions>();
  auto* cmd = exp->add_subcommand(
      "soundings",
      "The soundings strata ingest integrates (same scan preparation: ray-traced ranges,\n"
      "extrinsics, gates, duplicates, the poses given) as x y z in the site's projected CRS\n"
      "(the CRS of strata export dem), z in metres above the site datum (the COG's heights).\n"
      "xyz: one 'x y z' text line per sounding (mm); bin: three little-endian float64 per\n"
      "sounding (GMT -bi3d).");
  cmd->add_option("LOG", o->log, "vehicle log (.slog)")->required()->check(CLI::ExistingFile);
  cmd->add_option("--poses", o->poses, "trajectory T_map_body (TUM), as for strata ingest")
      ->required()
      ->check(CLI::ExistingFile);
  cmd->add_option("--out", o->out, "output file")->required();
  cmd->add_option("--format", o->format, "xyz | bin")
      ->check(CLI::IsMember({"xyz", "bin"}))
      ->capture_default_str();
  cmd->add_option("--crs", o->crs, "projected CRS (default: the site's, as strata export dem)");
  cmd->add_flag("--skip-corrupt", o->skip_corrupt, "resync past corrupt records");
  cmd->callback([o] { RunSoundings(*o); });
}

}  // namespace strata::apps
