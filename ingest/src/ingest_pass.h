/// @file ingest_pass.h
/// @brief Internal to IngestLog: its last stage, the ingest pass (prepare, register,
/// integrate, commit with products), as a class that owns what the stage keeps between
/// scans.
#pragma once

#include <cmath>
#include <cstdint>
#include <fstream>
#include <vector>

#include "strata/ingest/ingest_log.h"
#include "strata/ingest/map_registration.h"
#include "strata/ingest/scan_loop.h"
#include "strata/mapping/site_frame.h"
#include "strata/mapping/store.h"
#include "strata/mapping/tsdf_volume.h"

namespace strata::ingest::detail {

/// The JSON `parameters` of a version: the settings it was made with and the log's scan
/// records it accounts for ([scans_from, scans_to), where an interrupted ingest resumes).
std::string ParametersJson(const IngestOptions& o, const mapping::TsdfOptions& t, bool log_complete,
                           bool has_pose_records, uint64_t scans_from, uint64_t scans_to);

/// What the ingest pass works with, owned by IngestLog.
struct IngestPassContext {
  const IngestOptions& options;
  const proto::LogHeader& header;
  mapping::Store& store;
  mapping::TsdfVolume& volume;  ///< the store's latest map; the log's scans join it
  mapping::SiteFrame frame;
  bool poses_from_log = false;  ///< the log's own pose records (for the parameters)
  uint64_t records_from = 0;    ///< the first scan record of the first version (a resume)
  /// How a scan's pose is corrected before it is prepared: one of these, or neither.
  MapRegistrar* causal = nullptr;             ///< window by window, as a live system
  const CorrectionTrack* smoothed = nullptr;  ///< a first pass's smoothed corrections
  std::ofstream* registered_poses = nullptr;  ///< the corrected poses go here, if open
};

/// Scans prepared at their (corrected) poses and integrated in batches of batch_pings; a
/// version committed every version_every_s of data time and at the end, each with its
/// product tiles. With causal registration, scans wait in a window that is aligned to the
/// map before it joins the batch.
class IngestPass {
 public:
  IngestPass(IngestPassContext context, IngestSummary& summary);

  /// The scan loop's on_scan: cuts a version boundary if one is due, then takes the scan.
  Result<void> Add(const ScanVisit& scan);
  /// Commits what is left as the log's last version, marked complete; `scan_records`: the
  /// log's scan records, all accounted for.
  Result<void> Finish(uint64_t scan_records);

  ScanPreparer& preparer() { return prep_; }

 private:
  void FlushWindow();
  void Integrate();
  /// Commits the scans of the records before `records_to` (those not yet committed).
  Result<void> Commit(bool last, uint64_t records_to);
  void WritePose(double t, const Pose& p);

  IngestPassContext c_;
  IngestSummary& out_;
  ScanPreparer prep_;
  std::vector<PreparedScan> batch_;
  std::vector<PreparedScan> window_;  ///< causal registration: waiting to be aligned
  std::vector<Pose> window_poses_;
  // The version being filled: its first scan's time (which opens it), its data time span,
  // scans, first scan record, and the preparation counts when it opened.
  double v_t0_ = NAN, v_tmin_ = NAN, v_tmax_ = NAN;
  uint64_t v_scans_ = 0;
  uint64_t v_records_from_ = 0;
  ScanPrepStats v_prep_start_;
  std::vector<mapping::ScanId> v_scan_ids_;  ///< committed with the version
};

}  // namespace strata::ingest::detail
