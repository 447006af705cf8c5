/// @file scan_loop.cpp
/// @brief The one scan loop (scan_loop.h).
#include "strata/ingest/scan_loop.h"

#include <algorithm>
#include <cstring>
#include <filesystem>
#include <unordered_set>

#include "strata/ingest/log_reader.h"

namespace strata::ingest {

Result<std::unique_ptr<RecordSource>> OpenRecordSource(const std::string& path,
                                                       const RecordSourceOptions& options) {
  auto reader = LogReader::Open(
      path, {.skip_corrupt = options.skip_corrupt, .compute_sha256 = options.compute_sha256});
  if (!reader) return reader.error();
  return std::unique_ptr<RecordSource>(std::move(*reader));
}

uint64_t FileBytes(const std::string& path) {
  std::error_code ec;
  const uint64_t n = std::filesystem::file_size(path, ec);
  return ec ? 0 : n;
}

mapping::ScanKey ScanKeyOf(const std::string& vehicle_id, const std::string& serialized) {
  std::string bytes;
  bytes.reserve(vehicle_id.size() + 1 + serialized.size());
  bytes += vehicle_id;
  bytes += '\0';
  bytes += serialized;
  const mapping::Digest d = mapping::Sha256(bytes.data(), bytes.size());
  mapping::ScanKey k;
  std::copy(d.begin(), d.begin() + k.size(), k.begin());
  return k;
}

size_t ScanKeyHash::operator()(const mapping::ScanKey& k) const {
  size_t h;  // the key is a hash already: its first bytes are as good as any
  std::memcpy(&h, k.data(), sizeof h);
  return h;
}

Result<ScanLoopStats> ForEachScan(RecordSource& source, ScanPreparer& prep, const PoseSource& poses,
                                  const ScanLoopOptions& o,
                                  const std::function<Result<void>(const ScanVisit&)>& on_scan) {
  ScanLoopStats stats;
  // A scan record's identity: a hash of all of it (a record with the timestamp of another
  // but other contents is no duplicate).
  ScanKeySet seen;
  const std::string& vehicle = source.header().vehicle_id();
  proto::LogRecord r;
  uint64_t n = 0;
  while (true) {
    auto next = source.Next(r);
    if (!next) return next.error();
    if (!*next) return stats;
    if (o.progress && (++n & 4095) == 0 && o.total_bytes)
      o.progress(double(source.offset()) / double(o.total_bytes));
    if (r.has_sound_speed_profile()) {
      (void)prep.UseProfile(r.sound_speed_profile());  // a bad profile keeps the previous one
      continue;
    }
    if (!r.has_multibeam() && !r.has_range_scan()) continue;
    const uint64_t index = stats.scan_records++;
    const mapping::ScanKey key = ScanKeyOf(vehicle, r.SerializeAsString());
    if (!seen.insert(key).second) {
      ++stats.duplicates;  // logged twice: used once
      continue;
    }
    if (index < o.skip_records || r.t() <= o.skip_until_s) continue;  // committed before
    if (o.known && o.known->count(key)) {
      ++stats.known;  // in the map already: integrated once
      continue;
    }
    const auto pose = poses.PoseAt(r.t());
    if (!pose) {
      prep.CountNoPose(r);
      continue;
    }
    if (auto s = on_scan(ScanVisit{index, r, *pose, key}); !s) return s.error();
  }
}

Result<LogScansSummary> PrepareLogScans(const std::string& log_path, const PoseTrajectory& poses,
                                        const std::function<void(const PreparedScan&)>& on_scan,
                                        const ScanPrepOptions& config, bool skip_corrupt) {
  if (std::string why; !config.IsValid(&why))
    return MakeError(ErrorCode::kInvalidArgument, "scan prep config: " + why);
  auto source = OpenRecordSource(log_path, {.skip_corrupt = skip_corrupt});
  if (!source) return source.error();
  ScanPreparer prep((*source)->header(), config);
  const auto loop = ForEachScan(**source, prep, poses, {}, [&](const ScanVisit& v) -> Result<void> {
    const PreparedScan scan = prep.Prepare(v.record, v.pose);
    if (!scan.points_map.empty()) on_scan(scan);
    return {};
  });
  if (!loop) return loop.error();
  return LogScansSummary{.stats = prep.stats(), .duplicates = loop->duplicates};
}

}  // namespace strata::ingest
