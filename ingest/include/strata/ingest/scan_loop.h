/// @file scan_loop.h
/// @brief The one scan loop: each scan record of a record source, with its pose.
///
/// "For each scan record: pose, prepare, use" is written once, here. `strata ingest` (its
/// ingest pass and a smoothed registration's first pass), `strata export soundings`, the
/// cross-pass consistency, the tests and the benchmarks all go through ForEachScan, so a
/// sounding is selected and prepared the same way everywhere: sound speed profiles taken
/// into use in log order, a scan record logged twice (the same bytes) used once, a scan
/// without a pose counted and passed over.
#pragma once

#include <cmath>
#include <cstdint>
#include <functional>
#include <memory>
#include <string>
#include <unordered_set>

#include "strata/ingest/pose_trajectory.h"
#include "strata/ingest/record_source.h"
#include "strata/ingest/scan_prep.h"
#include "strata/mapping/store.h"
#include "strata/result.h"

namespace strata::ingest {

/// How a vehicle's records are read; every field has a default.
struct RecordSourceOptions {
  bool skip_corrupt = false;    ///< resync past corrupt records (reported as skipped ranges)
  bool compute_sha256 = false;  ///< the source file's SHA-256, for the versions' provenance
};

/// The record source of the file at `path`: Strata's log (.slog) today; the importers of
/// vendor formats plug in here. Errors: the source's (kIo, kCorrupt, kUnsupported, ...).
Result<std::unique_ptr<RecordSource>> OpenRecordSource(const std::string& path,
                                                       const RecordSourceOptions& options = {});

/// A scan's identity (mapping::ScanKey): the first 16 bytes of the SHA-256 of the
/// vehicle's id, a 0 byte, and the record's bytes (`serialized`). Vehicle, time and
/// content: the same ping is the same key whatever file or upload brings it.
mapping::ScanKey ScanKeyOf(const std::string& vehicle_id, const std::string& serialized);

struct ScanKeyHash {
  size_t operator()(const mapping::ScanKey& k) const;
};
using ScanKeySet = std::unordered_set<mapping::ScanKey, ScanKeyHash>;

/// One scan record met by ForEachScan.
struct ScanVisit {
  uint64_t index = 0;  ///< among the source's scan records, duplicates included
  const proto::LogRecord& record;
  const Pose& pose;             ///< the pose source's, at the record's time
  const mapping::ScanKey& key;  ///< its identity (ScanKeyOf)
};

/// Which scan records ForEachScan passes over before it asks for their pose, and progress.
struct ScanLoopOptions {
  /// A resume: the scan records before this index, and those at or before
  /// `skip_until_s`, are in committed versions.
  uint64_t skip_records = 0;
  double skip_until_s = -INFINITY;
  /// Scans the map holds already (Store::ScanKeys): passed over, counted as `known`.
  const ScanKeySet* known = nullptr;
  /// Given the share of `total_bytes` read every 4096 records, if set.
  std::function<void(double)> progress;
  uint64_t total_bytes = 0;
};

/// What ForEachScan went through.
struct ScanLoopStats {
  uint64_t scan_records = 0;  ///< multibeam pings and range scans read, duplicates included
  uint64_t duplicates = 0;    ///< the same bytes as a scan record before (used once)
  uint64_t known = 0;         ///< in options.known: brought before by another log or upload
};

/// Reads `source` to its end: each sound speed profile into `prep`'s use (a bad one keeps
/// the previous), each other record that is not a scan passed over; each scan record that
/// is no duplicate, not skipped and not known, and has a pose in `poses`, to on_scan in
/// log order (one
/// without a pose is counted by prep.CountNoPose). Stops at the first error of the source
/// or of on_scan. The caller prepares (prep.Prepare) at the pose, or at a pose it derives
/// from it (a registration's correction), when it uses the scan.
Result<ScanLoopStats> ForEachScan(RecordSource& source, ScanPreparer& prep, const PoseSource& poses,
                                  const ScanLoopOptions& options,
                                  const std::function<Result<void>(const ScanVisit&)>& on_scan);

/// What PrepareLogScans went through.
struct LogScansSummary {
  ScanPrepStats stats;
  uint64_t duplicates = 0;  ///< scan records logged twice (prepared once)
};

/// Every scan of the log at `log_path` prepared at its pose in `poses` as `strata ingest`
/// prepares it (ingest_log.h): sound speed profiles taken into use in log order, a scan
/// record logged twice prepared once, scans without a pose (outside the trajectory or in a
/// gap over 1 s) counted as no_pose. `on_scan` gets each scan with at least one point, in
/// log order. Errors: the log's (kIo, kCorrupt, ...).
Result<LogScansSummary> PrepareLogScans(const std::string& log_path, const PoseTrajectory& poses,
                                        const std::function<void(const PreparedScan&)>& on_scan,
                                        const ScanPrepOptions& config = {},
                                        bool skip_corrupt = false);

/// The size of the file at `path` in bytes, 0 if it has none (a FIFO, a device).
uint64_t FileBytes(const std::string& path);

}  // namespace strata::ingest
