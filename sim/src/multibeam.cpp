#include "strata/sim/multibeam.h"

#include <algorithm>
#include <cmath>
#include <string>
#include <vector>

namespace strata::sim {
namespace {

constexpr double kMaxSlope = 3.5;  // steepest terrain the safe step assumes
constexpr double kMinStepM = 0.05, kMaxStepM = 2.0;

/// Replaces the detections by beams x bins of echo intensity (5 cm range bins): a noise
/// floor, the bottom echo (Gaussian, 1.5 bins) at the detection, and a weaker multipath
/// echo at 1.6-2x the range, so that the strongest echo has to be picked.
void AddAcousticImage(proto::MultibeamPing& ping, const std::vector<double>& twtt,
                      const MultibeamNoise& noise, std::mt19937_64& rng) {
  const double c = ping.sound_speed_mps();
  const double bin_s = 2 * 0.05 / c;
  const double max_twtt = 2 * noise.max_range_m / 1400.0;
  const int bins = static_cast<int>(std::ceil(max_twtt / bin_s));
  std::string image(static_cast<size_t>(noise.beams) * bins, '\0');
  std::uniform_real_distribution<double> floor(4.0, 24.0), mp(1.6, 2.0);
  for (int b = 0; b < noise.beams; ++b) {
    const double peak = twtt[b] / bin_s, ghost = peak * mp(rng);
    for (int k = 0; k < bins; ++k) {
      double v = floor(rng);
      if (twtt[b] > 0) {
        v += 200 * std::exp(-0.5 * (k - peak) * (k - peak) / 2.25);
        v += 70 * std::exp(-0.5 * (k - ghost) * (k - ghost) / 9.0);
      }
      image[static_cast<size_t>(b) * bins + k] = static_cast<char>(std::clamp(v, 0.0, 255.0));
    }
  }
  auto* img = ping.mutable_image();
  img->set_beams(noise.beams);
  img->set_bins(bins);
  img->set_start_time_s(0.0);
  img->set_bin_duration_s(bin_s);
  img->set_intensity_u8(std::move(image));
  ping.clear_two_way_travel_time_s();
  ping.clear_quality();
}

}  // namespace

Eigen::Vector3d BeamDirection(double across_rad, double along_rad) {
  return {std::sin(along_rad), std::cos(along_rad) * std::sin(across_rad),
          std::cos(along_rad) * std::cos(across_rad)};
}

BeamHit CastBeam(const TerrainGrid& terrain, const ingest::SoundSpeedProfile& ssp,
                 double water_level_m, const Eigen::Vector3d& origin_map,
                 const Eigen::Vector3d& dir_map, double max_range_m) {
  BeamHit out;
  const double beta0 = std::acos(std::clamp(-dir_map.z(), -1.0, 1.0));  // from straight down
  if (beta0 > 85.0 * M_PI / 180) return out;  // near-horizontal or upward: no bottom return
  const Eigen::Vector2d h(dir_map.x(), dir_map.y());
  const Eigen::Vector2d az =
      h.norm() > 1e-12 ? Eigen::Vector2d(h / h.norm()) : Eigen::Vector2d(0, 0);
  const double depth0 = std::max(0.0, water_level_m - origin_map.z());
  auto point = [&](const ingest::RayPoint& rp) {
    return Eigen::Vector3d(origin_map.x() + az.x() * rp.horizontal_m,
                           origin_map.y() + az.y() * rp.horizontal_m,
                           origin_map.z() - (rp.depth_m - depth0));
  };
  auto clearance = [&](const Eigen::Vector3d& p) { return p.z() - terrain.Height(p.x(), p.y()); };

  ingest::RayWalker walker(ssp, depth0, beta0);
  ingest::RayPoint rp{depth0, 0, 0};
  Eigen::Vector3d p = origin_map;
  double c = clearance(p);
  if (c <= 0) return out;  // transducer inside the terrain
  while (true) {
    const double beta = walker.beta();
    const double step =
        std::clamp(c / (std::cos(beta) + kMaxSlope * std::sin(beta)), kMinStepM, kMaxStepM);
    const ingest::RayWalker before = walker;
    const double d_before = rp.depth_m;
    const double d_next = d_before + step * std::cos(beta);
    rp = walker.At(d_next);
    p = point(rp);
    if ((p - origin_map).norm() > max_range_m + kMaxStepM) return out;
    c = clearance(p);
    if (c > 0) continue;
    // Bisect the crossing in depth, probing from the walker before the step.
    double lo = d_before, hi = d_next;
    for (int it = 0; it < 40 && hi - lo > 1e-4; ++it) {
      const double mid = 0.5 * (lo + hi);
      ingest::RayWalker probe = before;
      (clearance(point(probe.At(mid))) > 0 ? lo : hi) = mid;
    }
    ingest::RayWalker probe = before;
    rp = probe.At(hi);
    p = point(rp);
    out.hit = true;
    out.p_map = p;
    out.twtt_s = 2 * rp.time_s;
    out.range_m = (p - origin_map).norm();
    const double b = probe.beta();
    const Eigen::Vector3d arriving(az.x() * std::sin(b), az.y() * std::sin(b), -std::cos(b));
    const Eigen::Vector3d n = terrain.Normal(p.x(), p.y());
    out.incidence_rad = std::acos(std::clamp(-arriving.dot(n), -1.0, 1.0));
    return out;
  }
}

proto::MultibeamPing MakePing(const TerrainGrid& terrain, const ingest::SoundSpeedProfile& ssp,
                              double water_level_m, const Eigen::Vector3d& origin_map,
                              const Eigen::Quaterniond& q_map_sonar, const MultibeamNoise& noise,
                              bool noiseless, uint32_t ping_number, std::mt19937_64& rng) {
  proto::MultibeamPing ping;
  ping.set_ping_number(ping_number);
  const double depth0 = std::max(0.0, water_level_m - origin_map.z());
  ping.set_sound_speed_mps(ssp.SpeedAt(depth0));
  const double width = noise.beam_width_deg * M_PI / 180;
  ping.set_tx_beam_width_rad(width);
  ping.set_rx_beam_width_rad(width);
  std::normal_distribution<double> gauss(0.0, 1.0);
  std::uniform_real_distribution<double> uni(0.0, 1.0);
  const double half = 0.5 * noise.swath_deg * M_PI / 180;
  std::vector<double> echo_twtt(noise.beams, 0.0);  // for the acoustic image
  for (int b = 0; b < noise.beams; ++b) {
    const double across = noise.beams > 1 ? -half + 2 * half * b / (noise.beams - 1) : 0.0;
    ping.add_across_angle_rad(static_cast<float>(across));
    ping.add_along_angle_rad(0.0f);
    const Eigen::Vector3d dir = q_map_sonar * BeamDirection(across, 0.0);
    const BeamHit hit = CastBeam(terrain, ssp, water_level_m, origin_map, dir, noise.max_range_m);
    // Draw every random number for every beam, so that one beam's outcome does not
    // shift the others' noise (keeps runs comparable across parameter changes).
    const double n_range = gauss(rng), u_outlier = uni(rng), u_kind = uni(rng), u_where = uni(rng);
    const bool returned = hit.hit && hit.range_m <= noise.max_range_m &&
                          hit.incidence_rad <= noise.max_incidence_deg * M_PI / 180;
    if (!returned) {
      ping.add_two_way_travel_time_s(0.0f);
      ping.add_intensity_db(-100.0f);
      ping.add_quality(0);
      continue;
    }
    double range = hit.range_m;
    if (!noiseless) {
      range += n_range * (noise.range_sigma_m + noise.range_sigma_frac * hit.range_m);
      if (u_outlier < noise.outlier_frac) {
        range = u_kind < 0.5 ? hit.range_m + (4 * u_where - 2)       // within 2 m of the surface
                             : 1.0 + u_where * (hit.range_m - 1.0);  // anywhere along the beam
      }
    }
    range = std::max(range, 0.1);
    // Travel time scales with the path: the refracted path is close to proportional.
    echo_twtt[b] = hit.twtt_s * range / hit.range_m;
    ping.add_two_way_travel_time_s(static_cast<float>(echo_twtt[b]));
    const double ci = std::max(std::cos(hit.incidence_rad), 1e-3);
    ping.add_intensity_db(
        static_cast<float>(-10 + 20 * std::log10(ci) - 40 * std::log10(hit.range_m)));
    const double inc_deg = hit.incidence_rad * 180 / M_PI;
    ping.add_quality(inc_deg < 60 ? 3 : inc_deg < 75 ? 2 : 1);
  }
  if (noise.acoustic_image) AddAcousticImage(ping, echo_twtt, noise, rng);
  return ping;
}

}  // namespace strata::sim
