#include "strata/ingest/scan_prep.h"

#include <algorithm>
#include <cmath>
#include <optional>

#include "rotation.h"

namespace strata::ingest {

void ScanPrepStats::Add(const ScanPrepStats& o) {
  scans += o.scans, beams += o.beams, kept += o.kept, no_detection += o.no_detection;
  bad_value += o.bad_value, range_gate += o.range_gate, angle_gate += o.angle_gate;
  quality_gate += o.quality_gate, no_pose += o.no_pose, no_extrinsic += o.no_extrinsic;
}

ScanPreparer::ScanPreparer(const proto::LogHeader& header, ScanPrepOptions config)
    : config_(config), water_level_m_(header.site().water_level_m()) {
  for (const auto& e : header.extrinsics()) {
    const auto& t = e.t_body_sensor_m();
    const auto& q = e.q_body_sensor();
    Eigen::Quaterniond qq(q.w(), q.x(), q.y(), q.z());
    if (qq.norm() < 1e-6) qq = Eigen::Quaterniond::Identity();  // unset = identity
    if (config_.boresight_rad.norm() > 0)
      qq = rotation::ExpQ(config_.boresight_rad) * qq.normalized();
    mounts_[e.sensor()] = {Eigen::Vector3d(t.x(), t.y(), t.z()), qq.normalized()};
  }
}

Result<void> ScanPreparer::UseProfile(const proto::SoundSpeedProfile& p) {
  std::vector<double> d(p.depth_m().begin(), p.depth_m().end());
  std::vector<double> c(p.speed_mps().begin(), p.speed_mps().end());
  try {
    ssp_ = SoundSpeedProfile(std::move(d), std::move(c));
  } catch (const std::invalid_argument& e) {
    return MakeError(ErrorCode::kInvalidArgument, e.what());
  }
  have_profile_ = true;
  return {};
}

void ScanPreparer::CountNoPose(const proto::LogRecord& record) {
  ++stats_.scans;
  ++stats_.no_pose;
  if (record.has_multibeam()) {
    stats_.beams += record.multibeam().across_angle_rad_size();
  } else if (record.has_range_scan()) {
    stats_.beams += record.range_scan().points_m_size() / 3;
  }
}

PreparedScan ScanPreparer::Prepare(const proto::LogRecord& record, const Pose& T) {
  PreparedScan out;
  out.t_s = record.t();
  out.source = record.source();
  if (!record.has_multibeam() && !record.has_range_scan()) return out;
  ++stats_.scans;
  const auto mount = mounts_.find(record.source());
  if (mount == mounts_.end()) {
    ++stats_.no_extrinsic;
    return out;
  }
  // Sensor pose in the map: T_map_sensor = T_map_body * T_body_sensor.
  out.origin_map = T.p_map + T.q_map_body * mount->second.t_body_sensor;
  const Eigen::Quaterniond q_map_sensor = T.q_map_body * mount->second.q_body_sensor;
  if (record.has_multibeam()) {
    PrepareMultibeam(record.multibeam(), out.origin_map, q_map_sensor, out);
    return out;
  }
  const auto& pts = record.range_scan().points_m();
  const int n = pts.size() / 3;
  stats_.beams += n;
  for (int i = 0; i < n; ++i) {
    const Eigen::Vector3d p_s(pts[3 * i], pts[3 * i + 1], pts[3 * i + 2]);
    const double r = p_s.norm();
    if (!p_s.allFinite()) {
      ++stats_.bad_value;
    } else if (r < config_.min_range_m || r > config_.max_range_m) {
      ++stats_.range_gate;
    } else {
      out.points_map.push_back((out.origin_map + q_map_sensor * p_s).cast<float>());
      out.range_m.push_back(static_cast<float>(r));
      ++stats_.kept;
    }
  }
  return out;
}

namespace {

/// Two-way time of the strongest echo of one beam's row, with parabolic sub-bin
/// interpolation; <= 0 if no echo stands out of the noise by `min_snr`.
double StrongestEcho(const uint8_t* row, uint32_t bins, const proto::AcousticImage& img,
                     double min_snr) {
  if (bins < 3) return -1;
  const uint32_t best = std::max_element(row, row + bins) - row;
  std::vector<uint8_t> sorted(row, row + bins);
  std::nth_element(sorted.begin(), sorted.begin() + bins / 2, sorted.end());
  const double median = std::max<double>(1.0, sorted[bins / 2]);
  if (row[best] < min_snr * median) return -1;
  double offset = 0;
  if (best > 0 && best + 1 < bins) {
    const double a = row[best - 1], b = row[best], c = row[best + 1];
    const double den = a - 2 * b + c;
    if (den < 0) offset = 0.5 * (a - c) / den;
  }
  return img.start_time_s() + (best + offset) * img.bin_duration_s();
}

}  // namespace

void ScanPreparer::PrepareMultibeam(const proto::MultibeamPing& ping, const Eigen::Vector3d& origin,
                                    const Eigen::Quaterniond& q_map_sonar, PreparedScan& out) {
  const int n = ping.across_angle_rad_size();
  stats_.beams += n;
  // At most one point per beam: each ping's vectors allocated once, not grown by doubling
  // (up to twice the points, held while the ping waits in its batch).
  out.points_map.reserve(out.points_map.size() + size_t(n));
  out.range_m.reserve(out.range_m.size() + size_t(n));
  out.beam_width_rad = std::max(ping.tx_beam_width_rad(), ping.rx_beam_width_rad());
  const bool has_range = ping.range_m_size() == n;
  const bool has_twtt = ping.two_way_travel_time_s_size() == n;
  const bool has_quality = ping.quality_size() == n;
  const auto& img = ping.image();
  const bool has_image = !has_twtt && !has_range && img.beams() == static_cast<uint32_t>(n) &&
                         img.bins() > 0 &&
                         img.intensity_u8().size() == size_t{img.beams()} * img.bins();
  // Without a logged profile, use the transducer's sound speed everywhere (straight rays).
  std::optional<SoundSpeedProfile> fallback;
  if (!have_profile_) {
    fallback.emplace(
        std::vector<double>{0.0},
        std::vector<double>{ping.sound_speed_mps() > 0 ? ping.sound_speed_mps() : 1500.0});
  }
  const SoundSpeedProfile& ssp = have_profile_ ? ssp_ : *fallback;  // no copy per ping
  const double depth0 = std::max(0.0, water_level_m_ - origin.z());
  const double max_across = config_.max_abs_across_deg * M_PI / 180;
  const bool has_along = ping.along_angle_rad_size() == n;
  for (int b = 0; b < n; ++b) {
    if (has_quality && ping.quality(b) == 0) {
      ++stats_.no_detection;
      continue;
    }
    if (has_quality && ping.quality(b) < config_.min_quality) {
      ++stats_.quality_gate;
      continue;
    }
    const double across = ping.across_angle_rad(b),
                 along = has_along ? ping.along_angle_rad(b) : 0.0;
    if (!std::isfinite(across) || !std::isfinite(along)) {
      ++stats_.bad_value;
      continue;
    }
    if (std::fabs(across) > max_across) {
      ++stats_.angle_gate;
      continue;
    }
    // Beam direction in the sonar frame (proto/strata/log.proto), then in the map.
    const Eigen::Vector3d d_s(std::sin(along), std::cos(along) * std::sin(across),
                              std::cos(along) * std::cos(across));
    const Eigen::Vector3d d = q_map_sonar * d_s;
    Eigen::Vector3d p;
    if (has_range) {
      const double r = ping.range_m(b);
      if (!std::isfinite(r) || r <= 0) {
        ++(r == 0 ? stats_.no_detection : stats_.bad_value);
        continue;
      }
      p = origin + r * d;
    } else {
      double twtt = -1;
      if (has_twtt) {
        twtt = ping.two_way_travel_time_s(b);
      } else if (has_image) {
        twtt = StrongestEcho(
            reinterpret_cast<const uint8_t*>(img.intensity_u8().data()) + size_t(b) * img.bins(),
            img.bins(), img, config_.min_echo_snr);
      }
      if (!std::isfinite(twtt) || twtt < 0) {
        ++(std::isfinite(twtt) && has_image ? stats_.no_detection : stats_.bad_value);
        continue;
      }
      if (twtt == 0) {
        ++stats_.no_detection;
        continue;
      }
      // Ray trace the one-way time through the profile (downward beams; an upward or
      // horizontal beam is taken as straight at the transducer's speed).
      const double beta = std::acos(std::clamp(-d.z(), -1.0, 1.0));
      if (beta < 89.0 * M_PI / 180) {
        const RayPoint rp = PointAtTime(ssp, depth0, beta, 0.5 * twtt);
        const Eigen::Vector2d h(d.x(), d.y());
        const Eigen::Vector2d az =
            h.norm() > 1e-12 ? Eigen::Vector2d(h / h.norm()) : Eigen::Vector2d(0, 0);
        p = Eigen::Vector3d(origin.x() + az.x() * rp.horizontal_m,
                            origin.y() + az.y() * rp.horizontal_m,
                            origin.z() - (rp.depth_m - depth0));
      } else {
        p = origin + 0.5 * twtt * ssp.SpeedAt(depth0) * d;
      }
    }
    const double r = (p - origin).norm();
    if (r < config_.min_range_m || r > config_.max_range_m) {
      ++stats_.range_gate;
      continue;
    }
    out.points_map.push_back(p.cast<float>());
    out.range_m.push_back(static_cast<float>(r));
    ++stats_.kept;
  }
}

}  // namespace strata::ingest
