/// @file ingest_log.h
/// @brief `strata ingest`: a vehicle log into a store, as one or more versions.
///
/// Pipeline: hash the log (SHA-256; a log already in the store is not ingested twice, and
/// an interrupted one resumes after its last committed version),
/// rebuild the latest version's TSDF, then per record: sound speed profiles into use,
/// scans prepared at their poses (scan_prep.h) and integrated in batches (TSDF ray
/// model), a version committed every `version_every_s` of data time and at the end.
#pragma once

#include <functional>
#include <string>
#include <vector>

#include "strata/ingest/log_reader.h"
#include "strata/ingest/map_registration.h"
#include "strata/ingest/scan_prep.h"
#include "strata/mapping/tsdf_volume.h"
#include "strata/result.h"

namespace strata::ingest {

struct IngestOptions {
  std::string log_path;
  /// The log's name in its versions' provenance ("" = the file name of log_path): the
  /// server gives the name the uploader sent, not its staging file's.
  std::string log_name;
  std::string store_dir;       ///< created from the log header's site if missing
  std::string poses_path;      ///< TUM T_map_body; empty = the log's pose records, else localize
  double version_every_s = 0;  ///< 0 = one version per log
  size_t batch_pings = 600;    ///< scans per TSDF integration call
  float weight = 1.0f;         ///< per-sensor weight factor of this log's sonar
  bool beam_model = false;     ///< cone of each ping's beam width instead of one ray per beam
  bool skip_corrupt = false;
  ScanPrepOptions prep;
  /// Align each window of scans to the store's map before integrating it, and correct the
  /// poses by it (map_registration.h). The prior is the localization's covariance:
  /// the localizer's own, else the sidecar beside --poses (TRAJ.cov.jsonl), else
  /// `default_sigma_*`.
  bool register_to_map = false;
  /// With register_to_map: how the corrections are made.
  /// - false (the default): a first pass aligns every window of the log (to the store's
  ///   map before this log, plus the log's scans as they are aligned); the windows'
  ///   corrections are then smoothed (SmoothCorrections: each uses the windows after it
  ///   too) and the scans integrated at the smoothed poses. Twice the reading and
  ///   preparing, one more integration (ray model).
  /// - true: each window's correction as the forward filter has it then, as a live system
  ///   must; one pass. Its state is kept in each version for a resume.
  bool register_causal = false;
  MapRegistrationOptions registration;
  double default_sigma_pos_m = 0.1, default_sigma_rot_rad = 0.0087;
  /// If set, the scans' corrected poses (TUM) are written here (with --register).
  std::string registered_poses_path;
  /// False with a reason naming the field ("prep: ...", "registration: ...") if out of range.
  bool IsValid(std::string* why) const;
};

struct IngestSummary {
  bool already_ingested = false;
  bool resumed = false;           ///< an interrupted ingest of this log was completed
  bool localized = false;         ///< poses from LocalizeLog (no --poses, no pose records)
  std::vector<int64_t> versions;  ///< committed now (or found, if already ingested)
  std::string log_sha256;
  uint64_t scans = 0;
  ScanPrepStats prep;
  mapping::IntegrationStats tsdf;
  uint64_t truncated_bytes = 0;
  /// Scan records dropped as duplicates: the same bytes as one already read (a record
  /// logged twice is integrated once).
  uint64_t duplicates = 0;
  /// Scans the store held already, brought by another log or upload (a prefix of this
  /// log ingested before, an upload sent again): integrated once, by the version that
  /// first had them.
  uint64_t already_in_store = 0;
  /// --skip-corrupt: the byte ranges skipped as corrupt (offset, bytes, why).
  std::vector<SkippedRange> skipped;
  MapRegistrationStats registration;  ///< with register_to_map
};

/// Runs the pipeline. `progress` gets the fraction of the log read. Errors: the log's
/// (kIo, kCorrupt, ...), the store's (kConflict for a second writer, kIo naming the store
/// for a full disk or a read-only store), kInvalidArgument (no poses, bad trajectory, a
/// log of another site than the store's: nothing is written).
Result<IngestSummary> IngestLog(const IngestOptions& options,
                                const std::function<void(double)>& progress = nullptr);

}  // namespace strata::ingest
