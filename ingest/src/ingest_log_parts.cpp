/// @file ingest_log_parts.cpp
/// @brief The parts of IngestLog that stand alone (ingest_log_parts.h).
#include "ingest_log_parts.h"

#include <algorithm>
#include <filesystem>
#include <fstream>
#include <map>
#include <set>
#include <vector>

#include "ingest_pass.h"
#include "strata/ingest/scan_loop.h"
#include "strata/ingest/scan_prep.h"

namespace strata::ingest::detail {

namespace fs = std::filesystem;
using nlohmann::json;

ResumePoint ResumePointOf(const std::vector<mapping::VersionRecord>& existing) {
  ResumePoint at;
  for (const auto& v : existing) {
    at.committed_scans += v.pings;
    const json p = json::parse(v.parameters, nullptr, /*allow_exceptions=*/false);
    if (p.is_object() && p.value("log_complete", false)) {
      at.complete = true;
      return at;
    }
    if (p.is_object() && p.contains("log_scan_records") && p["log_scan_records"].is_object()) {
      const uint64_t to = p["log_scan_records"].value("to", uint64_t{0});
      if (to >= at.records && p.contains("registration_state"))
        at.registration = p["registration_state"];
      at.records = std::max(at.records, to);
    } else
      at.after_s = std::max(at.after_s, v.data_t1_s);
  }
  return at;
}

/// A resume is made with the settings of the interrupted run: others would make the
/// log's later versions another way than its first ones (nothing is written).
Result<void> CheckResumeSettings(const IngestOptions& o,
                                 const std::vector<mapping::VersionRecord>& existing,
                                 const mapping::Store& store, bool poses_from_log) {
  if (existing.empty()) return {};
  json before = json::parse(existing.back().parameters, nullptr, false);
  // Registration written before smoothing existed was causal.
  if (before.is_object() && before.contains("registration") && before["registration"].is_object() &&
      !before["registration"].contains("smoothed"))
    before["registration"]["smoothed"] = false;
  if (!before.is_object()) return {};
  const json now = json::parse(ParametersJson(o, store.site().tsdf, false, poses_from_log, 0, 0));
  if (const std::string diff = SettingsDiff(before, now); !diff.empty())
    return MakeError(ErrorCode::kInvalidArgument,
                     "log " + o.log_path + " was interrupted after version " +
                         std::to_string(existing.back().id) + " of store " + o.store_dir +
                         ", made with other settings than now (" + diff +
                         "); resume it with the options it was started with (nothing was "
                         "written)");
  return {};
}

/// The settings in which two versions' parameters (ParametersJson) differ, as "name:
/// before -> now" (at most four), leaving out what is meant to change from version to
/// version (the record range, completion, the registration's running state).
std::string SettingsDiff(const json& before, const json& now) {
  std::map<std::string, std::string> a, b;
  const std::function<void(const json&, const std::string&, std::map<std::string, std::string>&)>
      flatten = [&](const json& j, const std::string& prefix, auto& out) {
        for (auto it = j.begin(); it != j.end(); ++it) {
          const std::string key = prefix + it.key();
          if (key == "log_complete" || key == "log_scan_records" || key == "registration_state")
            continue;
          if (it->is_object())
            flatten(*it, key + ".", out);
          else
            out[key] = it->dump();
        }
      };
  flatten(before, "", a);
  flatten(now, "", b);
  std::set<std::string> keys;
  for (const auto& m : {&a, &b})
    for (const auto& [key, value] : *m) keys.insert(key);
  std::string diff;
  int n = 0;
  for (const std::string& key : keys) {
    const auto ia = a.find(key), ib = b.find(key);
    if (ia != a.end() && ib != b.end() && ia->second == ib->second) continue;
    if (++n > 4) return diff + ", ...";
    diff += (diff.empty() ? "" : ", ") + key + ": " + (ia != a.end() ? ia->second : "unset") +
            " -> " + (ib != b.end() ? ib->second : "unset");
  }
  return diff;
}

/// A resumed ingest's --registered-poses file cut back to the poses of the committed
/// versions (`lines`, one per scan): the interrupted run may have written poses of scans
/// that the resume integrates, and writes, again. The file is flushed before each commit,
/// so it holds at least those lines unless it is another file.
Result<void> KeepFirstLines(const std::string& path, uint64_t lines) {
  std::ifstream in(path, std::ios::binary);
  uint64_t n = 0, bytes = 0;
  if (in) {
    for (std::string line; n < lines && std::getline(in, line) && !in.eof(); ++n)
      bytes += line.size() + 1;
  }
  if (n < lines)
    return MakeError(ErrorCode::kInvalidArgument,
                     "cannot resume --registered-poses " + path + ": it holds " +
                         std::to_string(n) + " complete poses, the log's committed versions " +
                         std::to_string(lines) +
                         " (give the file of the interrupted run, or leave the option out; "
                         "nothing was written)");
  in.close();
  std::error_code ec;
  fs::resize_file(path, bytes, ec);
  if (ec) return MakeError(ErrorCode::kIo, "cannot write " + path + ": " + ec.message());
  return {};
}

/// The first pass of a smoothed --register (IngestOptions::register_causal): the log's
/// scans, selected as the ingest pass selects them, aligned window by window by
/// `registrar` to `map` and integrated into it (ray model) after; then the windows'
/// corrections smoothed. `map` is the store's map before this log (a scratch copy).
Result<CorrectionTrack> RegisterLog(const IngestOptions& o, const proto::LogHeader& header,
                                    const PoseTrajectory& trajectory, mapping::TsdfVolume& map,
                                    MapRegistrar& registrar, const ScanKeySet* known,
                                    const std::function<void(double)>& progress) {
  ScanPreparer prep(header, o.prep);
  auto source = OpenRecordSource(o.log_path, {.skip_corrupt = o.skip_corrupt});
  if (!source) return source.error();
  // Aligned windows join the map in batches of batch_pings, as in a causal ingest; unlike
  // it, with the ray model always (the map is only aligned to), and with no batch cut at
  // version boundaries.
  std::vector<PreparedScan> window, batch;
  std::vector<Pose> poses;
  const auto integrate = [&] {
    std::vector<mapping::ScanView> views;
    for (const auto& s : batch) views.push_back({s.origin_map, &s.points_map, o.weight});
    map.IntegrateRays(views);
    (void)map.TakeChanges();  // a scratch map: no versions
    batch.clear();
  };
  const auto flush = [&] {
    if (window.empty()) return;
    registrar.Register(map, window, poses);
    for (auto& s : window) batch.push_back(std::move(s));
    window.clear();
    poses.clear();
    if (batch.size() >= o.batch_pings) integrate();
  };
  const auto on_scan = [&](const ScanVisit& scan) -> Result<void> {
    const Pose corrected = registrar.Corrected(scan.pose);
    window.push_back(prep.Prepare(scan.record, corrected));
    poses.push_back(corrected);
    if (window.size() >= o.registration.window_pings) flush();
    return {};
  };
  const auto read = ForEachScan(
      **source, prep, trajectory,
      {.known = known, .progress = progress, .total_bytes = FileBytes(o.log_path)}, on_scan);
  if (!read) return read.error();
  flush();
  const auto& windows = registrar.windows();
  std::vector<double> t;
  for (const auto& w : windows) t.push_back(w.t_s);
  return CorrectionTrack(std::move(t), SmoothCorrections(windows));
}

}  // namespace strata::ingest::detail
