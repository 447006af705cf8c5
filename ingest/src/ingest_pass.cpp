/// @file ingest_pass.cpp
/// @brief The ingest pass of IngestLog (ingest_pass.h).
#include "ingest_pass.h"

#include <chrono>
#include <filesystem>
#include <nlohmann/json.hpp>

#include "strata/mapping/products.h"

namespace strata::ingest::detail {

namespace fs = std::filesystem;
using nlohmann::json;

namespace {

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

double Now() {
  return std::chrono::duration<double>(std::chrono::system_clock::now().time_since_epoch()).count();
}

}  // namespace

std::string ParametersJson(const IngestOptions& o, const mapping::TsdfOptions& t, bool log_complete,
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

IngestPass::IngestPass(IngestPassContext context, IngestSummary& summary)
    : c_(std::move(context)),
      out_(summary),
      prep_(c_.header, c_.options.prep),
      v_records_from_(c_.records_from) {}

void IngestPass::WritePose(double t, const Pose& p) {
  // One whole line per scan (a resume counts the lines).
  *c_.registered_poses << TumLine(t, p.p_map, p.q_map_body);
}

void IngestPass::FlushWindow() {
  if (window_.empty()) return;
  // To the map as it is: the store's and this log's scans integrated so far. Aligning
  // to the store's map alone was measured worse on hrov (its pit floor is flat at the
  // resolution of the surface survey; see BENCHMARKS.md).
  c_.causal->Register(c_.volume, window_, window_poses_);
  for (size_t i = 0; i < window_.size(); ++i) {
    if (c_.registered_poses) WritePose(window_[i].t_s, window_poses_[i]);
    batch_.push_back(std::move(window_[i]));
  }
  window_.clear();
  window_poses_.clear();
}

void IngestPass::Integrate() {
  if (c_.causal) FlushWindow();
  std::vector<mapping::ScanView> views;
  for (const auto& s : batch_) {
    mapping::ScanView v{s.origin_map, &s.points_map, c_.options.weight};
    if (c_.options.beam_model) v.beam_width_rad = s.beam_width_rad;
    views.push_back(v);
  }
  const auto st = c_.volume.IntegrateRays(views);
  out_.tsdf.rays += st.rays;
  out_.tsdf.surface_updates += st.surface_updates;
  out_.tsdf.carved += st.carved;
  out_.tsdf.removed += st.removed;
  batch_.clear();
}

Result<void> IngestPass::Add(const ScanVisit& scan) {
  const IngestOptions& o = c_.options;
  const double t = scan.record.t();
  // A boundary is cut by a scan that is integrated, so that the log's last version is
  // the one marked complete even when the scans after it have no pose.
  if (o.version_every_s > 0 && v_scans_ > 0 && t - v_t0_ >= o.version_every_s) {
    if (auto c = Commit(false, scan.index); !c) return c.error();  // this record opens the next
  }
  if (c_.causal) {
    const Pose corrected = c_.causal->Corrected(scan.pose);
    window_.push_back(prep_.Prepare(scan.record, corrected));
    window_poses_.push_back(corrected);
    if (window_.size() >= o.registration.window_pings) FlushWindow();
  } else if (c_.smoothed) {
    const Pose corrected = c_.smoothed->Corrected(scan.pose, t);
    batch_.push_back(prep_.Prepare(scan.record, corrected));
    if (c_.registered_poses) WritePose(t, corrected);
  } else {
    batch_.push_back(prep_.Prepare(scan.record, scan.pose));
  }
  ++out_.scans;
  ++v_scans_;
  v_scan_ids_.push_back({t, scan.key});
  if (std::isnan(v_t0_)) v_t0_ = v_tmin_ = v_tmax_ = t;  // v_t0 opens the version
  v_tmin_ = std::min(v_tmin_, t);  // a ping logged late stays inside the data time
  v_tmax_ = std::max(v_tmax_, t);
  if (batch_.size() >= o.batch_pings) Integrate();
  return {};
}

Result<void> IngestPass::Finish(uint64_t scan_records) { return Commit(true, scan_records); }

Result<void> IngestPass::Commit(bool last, uint64_t records_to) {
  const IngestOptions& o = c_.options;
  Integrate();
  if (v_scans_ == 0) return {};
  mapping::VersionRecord v;
  v.data_t0_s = v_tmin_;
  v.data_t1_s = v_tmax_;
  v.vehicle = c_.header.vehicle_id();
  v.log_name = o.log_name.empty() ? fs::path(o.log_path).filename().string() : o.log_name;
  v.log_sha256 = out_.log_sha256;
  v.software = "strata 0.1.0";
  v.parameters =
      ParametersJson(o, c_.volume.config(), last, c_.poses_from_log, v_records_from_, records_to);
  if (c_.causal) {
    // Its state after this version: where a resumed ingest continues from.
    json j = json::parse(v.parameters);
    const auto& corr = c_.causal->correction();
    const auto& P = c_.causal->covariance();
    j["registration_state"] = {{"c", std::vector<double>(corr.data(), corr.data() + 6)},
                               {"P", std::vector<double>(P.data(), P.data() + 36)},
                               {"t_last", c_.causal->last_time()}};
    v.parameters = j.dump();
  }
  v.calibration = CalibrationJson(c_.header);
  v.pings = v_scans_;
  v.points = prep_.stats().kept - v_prep_start_.kept;
  v.rejected = (prep_.stats().beams - v_prep_start_.beams) - v.points;
  // The version's product tiles commit with it (products.h).
  const mapping::ChangeSet changes = c_.volume.TakeChanges();
  auto rows = mapping::UpdateProducts(c_.volume, changes, c_.frame, c_.store);
  if (!rows) return rows.error();
  // The version's poses reach the file before the version commits (a resume keeps them).
  if (c_.registered_poses && !c_.registered_poses->flush())
    return MakeError(ErrorCode::kIo, "cannot write " + o.registered_poses_path);
  v.commit_time_s = Now();  // after the products: the time the version becomes visible
  auto committed = c_.store.Commit(v, c_.volume, changes, std::move(*rows), v_scan_ids_);
  if (!committed) return committed.error();
  out_.versions.push_back(committed->id);
  v_scans_ = 0;
  v_records_from_ = records_to;
  v_t0_ = v_tmin_ = v_tmax_ = NAN;
  v_prep_start_ = prep_.stats();
  v_scan_ids_.clear();
  return {};
}

}  // namespace strata::ingest::detail
