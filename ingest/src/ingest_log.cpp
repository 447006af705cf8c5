/// @file ingest_log.cpp
/// @brief `strata ingest` (ingest_log.h) as its stages: the log's identity, where it stands
/// in the store, the pose source, registration, the map, the ingest pass (ingest_pass.h).
#include "strata/ingest/ingest_log.h"

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <functional>
#include <memory>
#include <nlohmann/json.hpp>
#include <optional>
#include <unordered_set>

#include "ingest_log_parts.h"
#include "ingest_pass.h"
#include "strata/ingest/localizer.h"
#include "strata/ingest/scan_loop.h"
#include "strata/ingest/slam.h"
#include "strata/mapping/store.h"

namespace strata::ingest {
namespace {

namespace fs = std::filesystem;
using nlohmann::json;

mapping::SiteSettings SiteFromHeader(const proto::LogHeader& h) {
  mapping::SiteSettings s;
  s.name = h.site().name();
  s.origin_lat_deg = h.site().origin().lat_deg();
  s.origin_lon_deg = h.site().origin().lon_deg();
  s.origin_h_m = h.site().origin().height_m();
  s.vertical_datum = h.site().vertical_datum();
  s.water_level_m = h.site().water_level_m();
  s.projected_crs = h.site().projected_crs();
  return s;
}

/// Empty if the log's site is the store's, else why not. A site is its name and its
/// origin; a log that names no site, or no origin, is not refused for it.
std::string SiteMismatch(const proto::LogHeader& h, const mapping::SiteSettings& s) {
  const auto& o = h.site().origin();
  const std::string& name = h.site().name();
  // 1e-7 degrees is about a centimetre.
  const bool same_origin = (o.lat_deg() == 0 && o.lon_deg() == 0 && o.height_m() == 0) ||
                           (std::fabs(o.lat_deg() - s.origin_lat_deg) <= 1e-7 &&
                            std::fabs(o.lon_deg() - s.origin_lon_deg) <= 1e-7 &&
                            std::fabs(o.height_m() - s.origin_h_m) <= 0.01);
  const bool same_name = name.empty() || s.name.empty() || name == s.name;
  if (same_origin && same_name) return {};
  if (same_origin) return "is of site '" + name + "', but the store is of site '" + s.name + "'";
  char buf[512];
  std::snprintf(buf, sizeof buf,
                "is of site '%s' with origin (%.9f, %.9f, %.3f m) but the store's site '%s' has "
                "origin (%.9f, %.9f, %.3f m)",
                name.c_str(), o.lat_deg(), o.lon_deg(), o.height_m(), s.name.c_str(),
                s.origin_lat_deg, s.origin_lon_deg, s.origin_h_m);
  return buf;
}

/// The time span of a log's scan records (none: t0 > t1).
struct ScanSpan {
  double t0 = INFINITY, t1 = -INFINITY;
};

/// The log read once through: its identity (SHA-256, the versions' provenance and the key
/// of a resume), its header, the time span of its scans, and its own pose records (an
/// empty trajectory if none).
Result<PoseTrajectory> ReadLogIdentity(const IngestOptions& o, proto::LogHeader& header,
                                       ScanSpan& span, IngestSummary& out) {
  auto source =
      OpenRecordSource(o.log_path, {.skip_corrupt = o.skip_corrupt, .compute_sha256 = true});
  if (!source) return source.error();
  header = (*source)->header();
  std::vector<double> pose_t;
  std::vector<Pose> poses;
  proto::LogRecord r;
  while (true) {
    auto next = (*source)->Next(r);
    if (!next) return next.error();
    if (!*next) break;
    if (r.has_multibeam() || r.has_range_scan()) {
      span.t0 = std::min(span.t0, r.t());
      span.t1 = std::max(span.t1, r.t());
    }
    if (r.has_pose() && (pose_t.empty() || r.t() > pose_t.back())) {
      const auto& p = r.pose();
      pose_t.push_back(r.t());
      poses.push_back({{p.p_map_m().x(), p.p_map_m().y(), p.p_map_m().z()},
                       Eigen::Quaterniond(p.q_map_body().w(), p.q_map_body().x(),
                                          p.q_map_body().y(), p.q_map_body().z())
                           .normalized()});
    }
  }
  out.log_sha256 = (*source)->sha256_hex();
  out.truncated_bytes = (*source)->truncated_bytes();
  out.skipped = (*source)->skipped();
  if (pose_t.empty()) return PoseTrajectory();
  return PoseTrajectory(std::move(pose_t), std::move(poses));
}

/// The store at o.store_dir (created from the log header's site if missing).
Result<std::unique_ptr<mapping::Store>> OpenStoreFor(const IngestOptions& o,
                                                     const proto::LogHeader& header) {
  auto store = fs::exists(fs::path(o.store_dir) / "store.sqlite")
                   ? mapping::OpenSqliteStore(o.store_dir, mapping::OpenMode::kWrite)
                   : mapping::CreateSqliteStore(o.store_dir, SiteFromHeader(header));
  if (!store) return store.error();
  return store;
}

/// A log of another site than the store's is refused (nothing is written).
Result<void> CheckSite(const IngestOptions& o, const proto::LogHeader& header,
                       const mapping::Store& store) {
  if (const std::string why = SiteMismatch(header, store.site()); !why.empty()) {
    return MakeError(ErrorCode::kInvalidArgument, "log " + o.log_path + " " + why + " (store " +
                                                      o.store_dir +
                                                      "); nothing was written: a log goes into "
                                                      "the store of its own site");
  }
  return {};
}

/// The prior of scan-to-map registration, per time: the localization's covariance, else
/// the sidecar beside --poses (TRAJ.cov.jsonl), else `fallback`.
Result<PoseCovAt> RegistrationPrior(const IngestOptions& o,
                                    const std::shared_ptr<LocalizationResult>& localization,
                                    const Eigen::Matrix<double, 6, 6>& fallback) {
  if (localization) {
    return PoseCovAt([localization, fallback](double t) {
      PoseWithCov pc;
      return localization->At(t, pc) ? pc.cov : fallback;
    });
  }
  if (!o.poses_path.empty()) {
    std::string base = o.poses_path;
    if (base.size() > 4 && base.substr(base.size() - 4) == ".tum") base.resize(base.size() - 4);
    if (fs::exists(base + ".cov.jsonl")) {
      auto sigmas = ReadCovSigmas(base + ".cov.jsonl");
      if (!sigmas) return sigmas.error();
      auto table = std::make_shared<std::vector<PoseSigma>>(std::move(*sigmas));
      return PoseCovAt([table, fallback](double t) {
        if (table->empty()) return fallback;
        const PoseSigma s = SigmaAt(*table, t, PoseSigma{});
        Eigen::Matrix<double, 6, 6> c = Eigen::Matrix<double, 6, 6>::Zero();
        c.diagonal() << s.pos_m.cwiseAbs2(), s.rot_rad.cwiseAbs2();
        return c;
      });
    }
  }
  return PoseCovAt([fallback](double) { return fallback; });
}

/// Scan-to-map registration set up: the registrar with its prior (resumed from the state
/// an interrupted causal run committed, so that the versions are those an uninterrupted
/// run gives), and the file of the corrected poses (cut back to the committed scans'
/// when resuming).
Result<void> SetUpRegistration(const IngestOptions& o,
                               const std::shared_ptr<LocalizationResult>& localization,
                               const detail::ResumePoint& resume,
                               std::optional<MapRegistrar>& registrar, std::ofstream& poses_out) {
  Eigen::Matrix<double, 6, 6> fallback = Eigen::Matrix<double, 6, 6>::Zero();
  fallback.diagonal() << Eigen::Vector3d::Constant(o.default_sigma_pos_m * o.default_sigma_pos_m),
      Eigen::Vector3d::Constant(o.default_sigma_rot_rad * o.default_sigma_rot_rad);
  auto prior = RegistrationPrior(o, localization, fallback);
  if (!prior) return prior.error();
  registrar.emplace(o.registration, std::move(*prior), fallback);
  const json& state = resume.registration;
  if (o.register_causal && state.is_object()) {
    const auto c = state.value("c", std::vector<double>{});
    const auto P = state.value("P", std::vector<double>{});
    if (c.size() == 6 && P.size() == 36) {
      registrar->Restore(Eigen::Map<const Eigen::Matrix<double, 6, 1>>(c.data()),
                         Eigen::Map<const Eigen::Matrix<double, 6, 6>>(P.data()),
                         state.value("t_last", 0.0));
    }
  }
  if (o.registered_poses_path.empty()) return {};
  if (resume.resuming()) {
    if (auto k = detail::KeepFirstLines(o.registered_poses_path, resume.committed_scans); !k)
      return k.error();
  }
  poses_out.open(o.registered_poses_path, resume.resuming() ? std::ios::app : std::ios::trunc);
  if (!poses_out) return MakeError(ErrorCode::kIo, "cannot write " + o.registered_poses_path);
  return {};
}

/// A smoothed registration's first pass, on the map as it was before this log (also when
/// resuming, so that a resumed ingest gets the corrections of an uninterrupted one), in a
/// scratch map that is gone when it returns (one map at a time in memory).
Result<CorrectionTrack> SmoothedCorrections(const IngestOptions& o, const proto::LogHeader& header,
                                            const PoseTrajectory& trajectory,
                                            const mapping::Store& store,
                                            const std::vector<mapping::VersionRecord>& existing,
                                            const std::vector<mapping::VersionRecord>& all,
                                            MapRegistrar& registrar, const ScanKeySet& known,
                                            const std::function<void(double)>& progress) {
  const int64_t base = !existing.empty() ? existing.front().parent
                       : all.empty()     ? 0
                                         : all.back().id;
  mapping::TsdfVolume scratch(store.site().tsdf);
  if (base > 0) {
    if (auto r = store.Reconstruct(base, scratch); !r) return r.error();
  }
  return detail::RegisterLog(o, header, trajectory, scratch, registrar, &known, progress);
}

/// The pose source as far as it is known before the store is: the trajectory given, else
/// the log's own pose records (empty if it has none: then the localizer's, LocalizeForIngest).
Result<PoseTrajectory> GivenPoses(const IngestOptions& o, PoseTrajectory own_poses) {
  if (o.poses_path.empty()) return own_poses;
  return PoseTrajectory::ReadTum(o.poses_path);
}

/// The scans in the log's time span that other logs or uploads brought: left out (a
/// scan's identity, not its log's, decides). This log's own committed scans are a
/// resume's, skipped by position as an uninterrupted run would have them.
Result<ScanKeySet> KnownScans(const mapping::Store& store, const ScanSpan& span,
                              const std::vector<mapping::VersionRecord>& existing) {
  ScanKeySet known;
  if (span.t0 > span.t1) return known;
  auto scans = store.ScanKeys(span.t0, span.t1);
  if (!scans) return scans.error();
  std::unordered_set<int64_t> own;
  for (const auto& v : existing) own.insert(v.id);
  for (const auto& sc : *scans)
    if (!own.count(sc.version)) known.insert(sc.key);
  return known;
}

/// No poses given and none in the log: its navigation records fused (localizer.h).
Result<std::shared_ptr<LocalizationResult>> LocalizeForIngest(const IngestOptions& o) {
  LocalizerOptions lo;
  lo.skip_corrupt = o.skip_corrupt;
  auto loc = LocalizeLog(o.log_path, lo);
  if (!loc)
    return MakeError(loc.error().code, loc.error().message +
                                           " (the log has no pose records either; give "
                                           "--poses TRAJ.tum)");
  return std::make_shared<LocalizationResult>(std::move(*loc));
}

/// The map as of the store's latest version (`all`: its versions), into `volume`.
Result<void> LoadLatest(const mapping::Store& store, const std::vector<mapping::VersionRecord>& all,
                        mapping::TsdfVolume& volume) {
  if (all.empty()) return {};
  return store.Reconstruct(all.back().id, volume);
}

/// The ingest pass fed by the scan loop: each scan of the log that is not in a committed
/// version or in the store already, at its pose, prepared, registered, integrated; the
/// versions committed with their products.
Result<void> RunIngestPass(const detail::IngestPassContext& context,
                           const PoseTrajectory& trajectory, const detail::ResumePoint& resume,
                           const ScanKeySet& known, const std::function<void(double)>& progress,
                           IngestSummary& out) {
  const IngestOptions& o = context.options;
  detail::IngestPass pass(context, out);
  auto source = OpenRecordSource(o.log_path, {.skip_corrupt = o.skip_corrupt});
  if (!source) return source.error();
  const auto loop = ForEachScan(**source, pass.preparer(), trajectory,
                                {.skip_records = resume.records,
                                 .skip_until_s = resume.after_s,
                                 .known = &known,
                                 .progress = progress,
                                 .total_bytes = FileBytes(o.log_path)},
                                [&pass](const ScanVisit& scan) { return pass.Add(scan); });
  if (!loop) return loop.error();
  out.duplicates = loop->duplicates;
  out.already_in_store = loop->known;
  if (auto c = pass.Finish(loop->scan_records); !c) return c.error();
  out.prep = pass.preparer().stats();
  return {};
}

/// `progress` for a pass that is the share [p0, p0 + 0.5) of the work when there are two
/// passes, the whole of it when there is one.
std::function<void(double)> PassProgress(const std::function<void(double)>& progress,
                                         bool two_passes, double p0) {
  if (!progress) return nullptr;
  if (!two_passes) return progress;
  return [&progress, p0](double f) { progress(p0 + 0.5 * f); };
}

}  // namespace

Result<IngestSummary> IngestLog(const IngestOptions& o,
                                const std::function<void(double)>& progress) {
  if (std::string why; !o.IsValid(&why))
    return MakeError(ErrorCode::kInvalidArgument, "ingest options: " + why);
  IngestSummary out;
  // 1. The log's identity and its own pose records.
  proto::LogHeader header;
  ScanSpan span;
  auto own_poses = ReadLogIdentity(o, header, span, out);
  if (!own_poses) return own_poses.error();
  // 2. The pose source as far as it is known before the store is (step 4 for the rest).
  auto given = GivenPoses(o, std::move(*own_poses));
  if (!given) return given.error();
  PoseTrajectory trajectory = std::move(*given);
  const bool localize = trajectory.size() == 0;
  const bool poses_from_log = !localize && o.poses_path.empty();
  // 3. The store of the log's site, and where the log stands in it.
  auto store = OpenStoreFor(o, header);
  if (!store) return store.error();
  auto existing = (*store)->VersionsOfLog(out.log_sha256);
  if (!existing) return existing.error();
  const detail::ResumePoint resume = detail::ResumePointOf(*existing);
  if (resume.complete) {
    out.already_ingested = true;
    for (const auto& w : *existing) out.versions.push_back(w.id);
    return out;  // (whatever its site: it was taken in before)
  }
  if (auto c = CheckSite(o, header, **store); !c) return c.error();
  if (auto c = detail::CheckResumeSettings(o, *existing, **store, poses_from_log); !c)
    return c.error();
  auto known = KnownScans(**store, span, *existing);
  if (!known) return known.error();
  // 4. No poses given and none in the log: fuse its navigation records (localizer.h).
  std::shared_ptr<LocalizationResult> localization;
  if (localize) {
    auto loc = LocalizeForIngest(o);
    if (!loc) return loc.error();
    localization = std::move(*loc);
    trajectory = localization->Trajectory();
    out.localized = true;
  }
  // 5. Scan-to-map registration: the localization's covariance as the prior.
  std::optional<MapRegistrar> registrar;
  std::ofstream registered_out;
  if (o.register_to_map) {
    if (auto r = SetUpRegistration(o, localization, resume, registrar, registered_out); !r)
      return r.error();
  }
  // 6. The map: a smoothed registration's first pass first, then the latest version.
  auto all = (*store)->Versions();
  if (!all) return all.error();
  const bool smoothed = registrar && !o.register_causal;
  CorrectionTrack track;
  if (smoothed) {
    auto t = SmoothedCorrections(o, header, trajectory, **store, *existing, *all, *registrar,
                                 *known, PassProgress(progress, smoothed, 0));
    if (!t) return t.error();
    track = std::move(*t);
    out.registration = registrar->stats();
    registrar.reset();
  }
  mapping::TsdfVolume volume((*store)->site().tsdf);
  if (auto r = LoadLatest(**store, *all, volume); !r) return r.error();
  // 7. The ingest pass: each scan at its pose, prepared, registered, integrated; versions
  //    committed with their products.
  const auto& site = (*store)->site();
  const detail::IngestPassContext context{
      .options = o,
      .header = header,
      .store = **store,
      .volume = volume,
      .frame = mapping::SiteFrame({site.origin_lat_deg, site.origin_lon_deg, site.origin_h_m}),
      .poses_from_log = poses_from_log,
      .records_from = resume.records,
      .causal = registrar ? &*registrar : nullptr,
      .smoothed = smoothed ? &track : nullptr,
      .registered_poses = registered_out.is_open() ? &registered_out : nullptr};
  if (auto r = RunIngestPass(context, trajectory, resume, *known,
                             PassProgress(progress, smoothed, 0.5), out);
      !r)
    return r.error();
  // 8. The summary.
  out.resumed = resume.resuming();
  if (out.versions.empty() && !existing->empty()) {
    // Resumed, and nothing after the committed versions was integrated (the scans left
    // had no pose; an earlier binary then cut a boundary without marking the log
    // complete): the log is done as it is, with no empty version written.
    out.already_ingested = true;
    for (const auto& w : *existing) out.versions.push_back(w.id);
  }
  if (registrar) out.registration = registrar->stats();
  if (registered_out.is_open()) {
    registered_out.close();
    if (!registered_out)
      return MakeError(ErrorCode::kIo, "cannot write " + o.registered_poses_path);
  }
  return out;
}

}  // namespace strata::ingest
