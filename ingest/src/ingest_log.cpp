#include "strata/ingest/ingest_log.h"

#include <chrono>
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
#include "strata/ingest/localizer.h"
#include "strata/ingest/log_reader.h"
#include "strata/ingest/slam.h"
#include "strata/mapping/products.h"
#include "strata/mapping/store.h"

namespace strata::ingest {
namespace {

namespace fs = std::filesystem;
using detail::ForEachScanRecord;
using detail::KeepFirstLines;
using detail::RegisterLog;
using detail::ScanKey;
using detail::SettingsDiff;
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

std::string CalibrationJson(const proto::LogHeader& h) {
  json j = json::object();
  for (const auto& e : h.extrinsics()) {
    const auto& t = e.t_body_sensor_m();
    const auto& q = e.q_body_sensor();
    j[e.sensor()] = {{"t_body_sensor_m", {t.x(), t.y(), t.z()}},
                     {"q_body_sensor_xyzw", {q.x(), q.y(), q.z(), q.w()}}};
  }
  return j.dump();
}

std::string ParametersJson(const IngestOptions& o, const mapping::TsdfConfig& t, bool log_complete,
                           bool has_pose_records, uint64_t scans_from, uint64_t scans_to) {
  json j{{"log_complete", log_complete},
         // The log's scan records this version accounts for, [from, to) in the log's
         // order: where an interrupted ingest resumes.
         {"log_scan_records", {{"from", scans_from}, {"to", scans_to}}},
         {"tsdf",
          {{"voxel_m", t.voxel_m},
           {"truncation_m", t.truncation_m},
           {"w_max", t.w_max},
           {"carve_band_m", t.carve_band_m},
           {"carve_erosion", t.carve_erosion}}},
         {"sensor_model", o.beam_model ? "beam" : "ray"},
         {"weight", o.weight},
         {"batch_pings", o.batch_pings},
         {"version_every_s", o.version_every_s},
         {"poses", !o.poses_path.empty() ? fs::path(o.poses_path).filename().string()
                   : has_pose_records    ? "log pose records"
                                         : "strata localize (ESKF + RTS smoother)"},
         {"scan_prep",
          {{"min_range_m", o.prep.min_range_m},
           {"max_range_m", o.prep.max_range_m},
           {"max_abs_across_deg", o.prep.max_abs_across_deg},
           {"min_quality", o.prep.min_quality}}}};
  if (o.register_to_map)
    j["registration"] = {{"window_pings", o.registration.window_pings},
                         {"iterations", o.registration.iterations},
                         {"min_weight", o.registration.min_weight},
                         {"max_abs_sdf_m", o.registration.max_abs_sdf_m},
                         {"huber_m", o.registration.huber_m},
                         {"point_sigma_m", o.registration.point_sigma_m},
                         {"min_points", o.registration.min_points},
                         {"gate_chi2", o.registration.gate_chi2},
                         {"q_pos_m", o.registration.q_pos_m},
                         {"q_rot_rad", o.registration.q_rot_rad},
                         {"default_sigma_pos_m", o.default_sigma_pos_m},
                         {"default_sigma_rot_rad", o.default_sigma_rot_rad},
                         {"smoothed", !o.register_causal}};
  // Only when set, so that the parameters of a survey ingested without it stay as before.
  if (!o.prep.boresight_rad.isZero())
    j["scan_prep"]["boresight_deg"] = {o.prep.boresight_rad.x() * 180 / M_PI,
                                       o.prep.boresight_rad.y() * 180 / M_PI,
                                       o.prep.boresight_rad.z() * 180 / M_PI};
  return j.dump();
}

/// Empty if the log's site is the store's (or the log names no origin), else why not.
std::string SiteMismatch(const proto::LogHeader& h, const mapping::SiteSettings& s) {
  const auto& o = h.site().origin();
  if (o.lat_deg() == 0 && o.lon_deg() == 0 && o.height_m() == 0) return {};
  // 1e-7 degrees is about a centimetre.
  if (std::fabs(o.lat_deg() - s.origin_lat_deg) <= 1e-7 &&
      std::fabs(o.lon_deg() - s.origin_lon_deg) <= 1e-7 &&
      std::fabs(o.height_m() - s.origin_h_m) <= 0.01)
    return {};
  char buf[512];
  std::snprintf(buf, sizeof buf,
                "is of site '%s' with origin (%.9f, %.9f, %.3f m) but the store's site '%s' has "
                "origin (%.9f, %.9f, %.3f m)",
                h.site().name().c_str(), o.lat_deg(), o.lon_deg(), o.height_m(), s.name.c_str(),
                s.origin_lat_deg, s.origin_lon_deg, s.origin_h_m);
  return buf;
}

double Now() {
  return std::chrono::duration<double>(std::chrono::system_clock::now().time_since_epoch()).count();
}

}  // namespace

Result<IngestSummary> IngestLog(const IngestOptions& o,
                                const std::function<void(double)>& progress) {
  IngestSummary out;
  std::error_code size_ec;  // a FIFO or a device has none: LogReader::Open refuses it
  uint64_t file_bytes = fs::file_size(o.log_path, size_ec);
  if (size_ec) file_bytes = 0;
  // Pass 1: the log's SHA-256 (identity of the source) and its own pose records.
  std::vector<double> pose_t;
  std::vector<Pose> poses;
  proto::LogHeader header;
  {
    auto reader =
        LogReader::Open(o.log_path, {.skip_corrupt = o.skip_corrupt, .compute_sha256 = true});
    if (!reader) return reader.error();
    header = (*reader)->header();
    proto::LogRecord r;
    while (true) {
      auto next = (*reader)->Next(r);
      if (!next) return next.error();
      if (!*next) break;
      if (r.has_pose() && (pose_t.empty() || r.t() > pose_t.back())) {
        const auto& p = r.pose();
        pose_t.push_back(r.t());
        poses.push_back({{p.p_map_m().x(), p.p_map_m().y(), p.p_map_m().z()},
                         Eigen::Quaterniond(p.q_map_body().w(), p.q_map_body().x(),
                                            p.q_map_body().y(), p.q_map_body().z())
                             .normalized()});
      }
    }
    out.log_sha256 = (*reader)->sha256_hex();
    out.truncated_bytes = (*reader)->truncated_bytes();
    out.skipped = (*reader)->skipped();
  }
  PoseTrajectory trajectory;
  if (!o.poses_path.empty()) {
    auto t = PoseTrajectory::ReadTum(o.poses_path);
    if (!t) return t.error();
    trajectory = std::move(*t);
  } else if (!pose_t.empty()) {
    trajectory = PoseTrajectory(std::move(pose_t), std::move(poses));
  }
  const bool localize = trajectory.size() == 0;  // after the already-ingested check

  // The store, and the map as of its latest version.
  auto store = fs::exists(fs::path(o.store_dir) / "store.sqlite")
                   ? mapping::OpenSqliteStore(o.store_dir, mapping::OpenMode::kWrite)
                   : mapping::CreateSqliteStore(o.store_dir, SiteFromHeader(header));
  if (!store) return store.error();
  if (const std::string why = SiteMismatch(header, (*store)->site()); !why.empty()) {
    return MakeError(ErrorCode::kInvalidArgument, "log " + o.log_path + " " + why + " (store " +
                                                      o.store_dir +
                                                      "); nothing was written: a log goes into "
                                                      "the store of its own site");
  }
  auto existing = (*store)->VersionsOfLog(out.log_sha256);
  if (!existing) return existing.error();
  // A log whose last version is marked complete is done; one that was interrupted
  // (killed, disk full) resumes after the scan records its committed versions account
  // for, which gives the same versions an uninterrupted run would have (batches restart
  // at every version boundary). By record position, not data time: a ping logged out of
  // order, behind a version boundary's time, belongs to the version it was read in.
  // Versions written before the record range was kept resume after their data time.
  uint64_t resume_records = 0;
  double resume_after = -INFINITY;
  uint64_t committed_scans = 0;  // of this log, in its versions
  json resume_registration;      // the registration's state after the last committed version
  for (const auto& v : *existing) {
    committed_scans += v.pings;
    const json p = json::parse(v.parameters, nullptr, /*allow_exceptions=*/false);
    if (p.is_object() && p.value("log_complete", false)) {
      out.already_ingested = true;
      for (const auto& w : *existing) out.versions.push_back(w.id);
      return out;
    }
    if (p.is_object() && p.contains("log_scan_records") && p["log_scan_records"].is_object()) {
      const uint64_t to = p["log_scan_records"].value("to", uint64_t{0});
      if (to >= resume_records && p.contains("registration_state"))
        resume_registration = p["registration_state"];
      resume_records = std::max(resume_records, to);
    } else
      resume_after = std::max(resume_after, v.data_t1_s);
  }
  // A resume is made with the settings of the interrupted run: others would make the
  // log's later versions another way than its first ones (nothing is written).
  if (!existing->empty()) {
    json before = json::parse(existing->back().parameters, nullptr, false);
    // Registration written before smoothing existed was causal.
    if (before.is_object() && before.contains("registration") &&
        before["registration"].is_object() && !before["registration"].contains("smoothed"))
      before["registration"]["smoothed"] = false;
    if (before.is_object()) {
      const json now = json::parse(
          ParametersJson(o, (*store)->site().tsdf, false, !localize && o.poses_path.empty(), 0, 0));
      if (const std::string diff = SettingsDiff(before, now); !diff.empty())
        return MakeError(ErrorCode::kInvalidArgument,
                         "log " + o.log_path + " was interrupted after version " +
                             std::to_string(existing->back().id) + " of store " + o.store_dir +
                             ", made with other settings than now (" + diff +
                             "); resume it with the options it was started with (nothing was "
                             "written)");
    }
  }
  std::shared_ptr<LocalizationResult> localization;
  if (localize) {
    // No poses given and none in the log: fuse its navigation records (localizer.h).
    LocalizerOptions lo;
    lo.skip_corrupt = o.skip_corrupt;
    auto loc = LocalizeLog(o.log_path, lo);
    if (!loc)
      return MakeError(loc.error().code, loc.error().message +
                                             " (the log has no pose records either; give "
                                             "--poses TRAJ.tum)");
    trajectory = loc->Trajectory();
    localization = std::make_shared<LocalizationResult>(std::move(*loc));
    out.localized = true;
  }
  // Scan-to-map registration: the localization's covariance as the prior.
  std::optional<MapRegistrar> registrar;
  std::ofstream registered_out;
  if (o.register_to_map) {
    Eigen::Matrix<double, 6, 6> fallback = Eigen::Matrix<double, 6, 6>::Zero();
    fallback.diagonal() << Eigen::Vector3d::Constant(o.default_sigma_pos_m * o.default_sigma_pos_m),
        Eigen::Vector3d::Constant(o.default_sigma_rot_rad * o.default_sigma_rot_rad);
    PoseCovAt cov_at = [fallback](double) { return fallback; };
    if (localization) {
      cov_at = [localization, fallback](double t) {
        PoseWithCov pc;
        return localization->At(t, pc) ? pc.cov : fallback;
      };
    } else if (!o.poses_path.empty()) {
      std::string base = o.poses_path;
      if (base.size() > 4 && base.substr(base.size() - 4) == ".tum") base.resize(base.size() - 4);
      if (fs::exists(base + ".cov.jsonl")) {
        auto sigmas = ReadCovSigmas(base + ".cov.jsonl");
        if (!sigmas) return sigmas.error();
        auto table = std::make_shared<std::vector<PoseSigma>>(std::move(*sigmas));
        cov_at = [table, fallback](double t) {
          if (table->empty()) return fallback;
          const PoseSigma s = SigmaAt(*table, t, PoseSigma{});
          Eigen::Matrix<double, 6, 6> c = Eigen::Matrix<double, 6, 6>::Zero();
          c.diagonal() << s.pos_m.cwiseAbs2(), s.rot_rad.cwiseAbs2();
          return c;
        };
      }
    }
    registrar.emplace(o.registration, cov_at, fallback);
    // Resuming: from the state the interrupted run had committed, so that the versions
    // are those an uninterrupted run gives.
    if (o.register_causal && resume_registration.is_object()) {
      const auto c = resume_registration.value("c", std::vector<double>{});
      const auto P = resume_registration.value("P", std::vector<double>{});
      if (c.size() == 6 && P.size() == 36) {
        registrar->Restore(Eigen::Map<const Eigen::Matrix<double, 6, 1>>(c.data()),
                           Eigen::Map<const Eigen::Matrix<double, 6, 6>>(P.data()),
                           resume_registration.value("t_last", 0.0));
      }
    }
    if (!o.registered_poses_path.empty()) {
      const bool resuming = resume_records > 0 || std::isfinite(resume_after);
      if (resuming) {
        if (auto k = KeepFirstLines(o.registered_poses_path, committed_scans); !k) return k.error();
      }
      registered_out.open(o.registered_poses_path, resuming ? std::ios::app : std::ios::trunc);
      if (!registered_out)
        return MakeError(ErrorCode::kIo, "cannot write " + o.registered_poses_path);
    }
  }
  auto all = (*store)->Versions();
  if (!all) return all.error();
  mapping::TsdfVolume volume((*store)->site().tsdf);
  const auto& site = (*store)->site();
  const mapping::SiteFrame frame({site.origin_lat_deg, site.origin_lon_deg, site.origin_h_m});
  // Smoothed registration: the first pass, on the map as it was before this log (also when
  // resuming, so that a resumed ingest gets the corrections of an uninterrupted one).
  const bool smoothed = registrar && !o.register_causal;
  CorrectionTrack track;
  const auto pass_progress = [&](double p0) -> std::function<void(double)> {
    if (!progress) return nullptr;
    if (!smoothed) return progress;
    return [&progress, p0](double f) { progress(p0 + 0.5 * f); };
  };
  if (smoothed) {
    const int64_t base = !existing->empty() ? existing->front().parent
                         : all->empty()     ? 0
                                            : all->back().id;
    mapping::TsdfVolume scratch(site.tsdf);
    if (base > 0) {
      if (auto r = (*store)->Reconstruct(base, scratch); !r) return r.error();
    }
    auto t = RegisterLog(o, header, trajectory, scratch, *registrar, pass_progress(0));
    if (!t) return t.error();
    track = std::move(*t);
    out.registration = registrar->stats();
    registrar.reset();
  }
  // After the first pass, whose scratch map is gone by now (one map at a time in memory).
  if (!all->empty()) {
    if (auto r = (*store)->Reconstruct(all->back().id, volume); !r) return r.error();
  }
  const auto ingest_progress = pass_progress(0.5);
  // One whole line per scan (a resume counts the lines).
  const auto write_pose = [&](double t, const Pose& p) {
    registered_out << TumLine(t, p.p_map, p.q_map_body);
  };

  // The ingest pass: prepare, integrate, commit.
  ScanPreparer prep(header, o.prep);
  std::vector<PreparedScan> batch;
  double v_t0 = NAN, v_tmin = NAN, v_tmax = NAN;
  uint64_t v_scans = 0;
  uint64_t scan_records = 0;  // scan records read so far (duplicates included)
  uint64_t v_records_from = resume_records;
  ScanPrepStats v_prep_start;
  // With registration, scans wait in a window that is aligned to the map before it joins
  // the batch.
  std::vector<PreparedScan> window;
  std::vector<Pose> window_poses;
  auto flush_window = [&] {
    if (window.empty()) return;
    // To the map as it is: the store's and this log's scans integrated so far. Aligning
    // to the store's map alone was measured worse on hrov (its pit floor is flat at the
    // resolution of the surface survey; see BENCHMARKS.md).
    registrar->Register(volume, window, window_poses);
    for (size_t i = 0; i < window.size(); ++i) {
      if (registered_out.is_open()) write_pose(window[i].t_s, window_poses[i]);
      batch.push_back(std::move(window[i]));
    }
    window.clear();
    window_poses.clear();
  };
  auto integrate = [&] {
    if (registrar) flush_window();
    std::vector<mapping::ScanView> views;
    for (const auto& s : batch) {
      mapping::ScanView v{s.origin_map, &s.points_map, o.weight};
      if (o.beam_model) v.beam_width_rad = s.beam_width_rad;
      views.push_back(v);
    }
    const auto st = volume.IntegrateRays(views);
    out.tsdf.rays += st.rays;
    out.tsdf.surface_updates += st.surface_updates;
    out.tsdf.carved += st.carved;
    out.tsdf.removed += st.removed;
    batch.clear();
  };
  // Commits the scans of the records before `records_to` (those not yet committed).
  auto commit = [&](bool last, uint64_t records_to) -> Result<void> {
    integrate();
    if (v_scans == 0) return {};
    mapping::VersionRecord v;
    v.data_t0_s = v_tmin;
    v.data_t1_s = v_tmax;
    v.vehicle = header.vehicle_id();
    v.log_name = o.log_name.empty() ? fs::path(o.log_path).filename().string() : o.log_name;
    v.log_sha256 = out.log_sha256;
    v.software = "strata 0.1.0";
    v.parameters = ParametersJson(o, volume.config(), last, !localize && o.poses_path.empty(),
                                  v_records_from, records_to);
    if (registrar) {
      // Its state after this version: where a resumed ingest continues from.
      json j = json::parse(v.parameters);
      const auto& c = registrar->correction();
      const auto& P = registrar->covariance();
      j["registration_state"] = {{"c", std::vector<double>(c.data(), c.data() + 6)},
                                 {"P", std::vector<double>(P.data(), P.data() + 36)},
                                 {"t_last", registrar->last_time()}};
      v.parameters = j.dump();
    }
    v.calibration = CalibrationJson(header);
    v.pings = v_scans;
    v.points = prep.stats().kept - v_prep_start.kept;
    v.rejected = (prep.stats().beams - v_prep_start.beams) - v.points;
    // The version's product tiles commit with it (products.h).
    const mapping::ChangeSet changes = volume.TakeChanges();
    auto rows = mapping::UpdateProducts(volume, changes, frame, **store);
    if (!rows) return rows.error();
    // The version's poses reach the file before the version commits (a resume keeps them).
    if (registered_out.is_open() && !registered_out.flush())
      return MakeError(ErrorCode::kIo, "cannot write " + o.registered_poses_path);
    v.commit_time_s = Now();  // after the products: the time the version becomes visible
    auto c = (*store)->Commit(v, volume, changes, std::move(*rows));
    if (!c) return c.error();
    out.versions.push_back(c->id);
    v_scans = 0;
    v_records_from = records_to;
    v_t0 = v_tmin = v_tmax = NAN;
    v_prep_start = prep.stats();
    return {};
  };
  auto reader = LogReader::Open(o.log_path, {.skip_corrupt = o.skip_corrupt});
  if (!reader) return reader.error();
  std::unordered_set<uint64_t> seen_scans;
  const auto on_scan = [&](const proto::LogRecord& r) -> Result<void> {
    const uint64_t record = scan_records++;
    if (!seen_scans.insert(ScanKey(r)).second) {
      ++out.duplicates;  // logged twice: integrated once
      return {};
    }
    if (record < resume_records || r.t() <= resume_after) return {};  // in a committed version
    const auto pose = trajectory.At(r.t());
    if (!pose) {
      prep.CountNoPose(r);
      return {};
    }
    // A boundary is cut by a scan that is integrated, so that the log's last version is
    // the one marked complete even when the scans after it have no pose.
    if (o.version_every_s > 0 && v_scans > 0 && r.t() - v_t0 >= o.version_every_s) {
      if (auto c = commit(false, record); !c) return c.error();  // this record opens the next
    }
    if (registrar) {
      const Pose corrected = registrar->Corrected(*pose);
      window.push_back(prep.Prepare(r, corrected));
      window_poses.push_back(corrected);
      if (window.size() >= o.registration.window_pings) flush_window();
    } else if (smoothed) {
      const Pose corrected = track.Corrected(*pose, r.t());
      batch.push_back(prep.Prepare(r, corrected));
      if (registered_out.is_open()) write_pose(r.t(), corrected);
    } else {
      batch.push_back(prep.Prepare(r, *pose));
    }
    ++out.scans;
    ++v_scans;
    if (std::isnan(v_t0)) v_t0 = v_tmin = v_tmax = r.t();  // v_t0 opens the version
    v_tmin = std::min(v_tmin, r.t());  // a ping logged late stays inside the data time
    v_tmax = std::max(v_tmax, r.t());
    if (batch.size() >= o.batch_pings) integrate();
    return {};
  };
  const auto read = ForEachScanRecord(**reader, prep, ingest_progress, file_bytes, on_scan);
  if (!read) return read.error();
  if (auto c = commit(true, scan_records); !c) return c.error();
  out.resumed = resume_records > 0 || std::isfinite(resume_after);
  if (out.versions.empty() && !existing->empty()) {
    // Resumed, and nothing after the committed versions was integrated (the scans left
    // had no pose; an earlier binary then cut a boundary without marking the log
    // complete): the log is done as it is, with no empty version written.
    out.already_ingested = true;
    for (const auto& w : *existing) out.versions.push_back(w.id);
  }
  out.prep = prep.stats();
  if (registrar) out.registration = registrar->stats();
  if (registered_out.is_open()) {
    registered_out.close();
    if (!registered_out)
      return MakeError(ErrorCode::kIo, "cannot write " + o.registered_poses_path);
  }
  return out;
}

}  // namespace strata::ingest
