/// @file scan_prep.h
/// @brief Multibeam pings and range scans -> map-frame points with their sensor origin.
///
/// Per beam: the detection (the two-way travel time, or the strongest echo of an
/// acoustic image), then the range through the current sound speed profile by ray
/// tracing (ingest/sound_speed.h), the sonar extrinsics of the log header, and the pose
/// at the ping time; gates on range, angle and quality, with counts of what was dropped.
#pragma once

#include <Eigen/Geometry>
#include <cstdint>
#include <functional>
#include <map>
#include <string>
#include <vector>

#include "strata/ingest/pose_trajectory.h"
#include "strata/ingest/sound_speed.h"
#include "strata/log.pb.h"
#include "strata/result.h"

namespace strata::ingest {

/// Gates; every field has a default.
struct ScanPrepOptions {
  double min_range_m = 0.5;
  double max_range_m = 100.0;
  double max_abs_across_deg = 75.0;  ///< beams further out than this are dropped
  uint32_t min_quality = 1;          ///< beams with a lower quality flag are dropped
  /// Acoustic images: the strongest echo must exceed this multiple of the beam's median.
  double min_echo_snr = 4.0;
  /// A correction of the scanning sensors' mounting from the log header: a rotation
  /// vector in the body frame, q_body_sensor -> exp(boresight) q_body_sensor (e.g. the
  /// boresight that strata slam estimates). Zero: the header as it is.
  Eigen::Vector3d boresight_rad = Eigen::Vector3d::Zero();
  /// False with a reason naming the field for a value out of range.
  bool IsValid(std::string* why) const;
};

/// One scan in the map frame.
struct PreparedScan {
  double t_s = 0;
  std::string source;
  Eigen::Vector3d origin_map = Eigen::Vector3d::Zero();  ///< sensor origin at the scan time
  std::vector<Eigen::Vector3f> points_map;               ///< one per kept beam
  std::vector<float> range_m;                            ///< straight-line origin -> point
  double beam_width_rad = 0;                             ///< 0 for a generic range scan
};

/// Why beams were dropped, summed over scans.
struct ScanPrepStats {
  uint64_t scans = 0, beams = 0, kept = 0;
  uint64_t no_detection = 0;  ///< quality 0, travel time 0, or no echo above the noise
  uint64_t bad_value = 0;     ///< NaN/inf/negative travel time or range
  uint64_t range_gate = 0, angle_gate = 0, quality_gate = 0;
  uint64_t no_pose = 0;       ///< scans without a pose at their time (all beams dropped)
  uint64_t no_extrinsic = 0;  ///< scans of a source without header extrinsics
  void Add(const ScanPrepStats& o);
};

/// Turns scan records into PreparedScans. Not thread-safe (keeps the current sound speed
/// profile); one per ingest.
class ScanPreparer {
 public:
  /// Reads the extrinsics and the site's water level from `header`.
  ScanPreparer(const proto::LogHeader& header, ScanPrepOptions config = {});

  /// Takes a sound speed profile record into use for later pings (depth below the surface).
  /// Errors (kInvalidArgument) name the bad sample; the previous profile stays in use.
  Result<void> UseProfile(const proto::SoundSpeedProfile& profile);

  /// A multibeam ping or range scan at `T_map_body`. Records of other types, and scans
  /// whose every beam is gated, give an empty scan. Counts go to stats().
  PreparedScan Prepare(const proto::LogRecord& record, const Pose& T_map_body);

  const ScanPrepStats& stats() const { return stats_; }
  /// Counts a scan that had no pose (for the caller, which looks the pose up).
  void CountNoPose(const proto::LogRecord& record);

 private:
  struct Mount {
    Eigen::Vector3d t_body_sensor;
    Eigen::Quaterniond q_body_sensor;
  };
  void PrepareMultibeam(const proto::MultibeamPing& ping, const Eigen::Vector3d& origin,
                        const Eigen::Quaterniond& q_map_sonar, PreparedScan& out);

  ScanPrepOptions config_;
  double water_level_m_ = 0;
  std::map<std::string, Mount> mounts_;
  SoundSpeedProfile ssp_;
  bool have_profile_ = false;
  ScanPrepStats stats_;
};

}  // namespace strata::ingest
