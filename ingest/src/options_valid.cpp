/// @file options_valid.cpp
/// @brief IsValid of strata::ingest's options structs, in the style of TsdfOptions's: one
/// rule a line, each written positively inside !( ) so that a NaN fails it. Where `strata`
/// checks an option (CLI::Range, PositiveNumber, NonNegativeNumber in apps/cmd_*.cpp) the
/// range here is the same, so a library caller (the server's ingest) is refused what the
/// command line is refused, with the same message.
#include <cmath>
#include <string>

#include "strata/ingest/consistency.h"
#include "strata/ingest/ingest_log.h"
#include "strata/ingest/localizer.h"
#include "strata/ingest/map_registration.h"
#include "strata/ingest/registration.h"
#include "strata/ingest/scan_prep.h"
#include "strata/ingest/slam.h"

namespace strata::ingest {
namespace {

bool Positive(double v) { return v > 0 && std::isfinite(v); }
bool NonNegative(double v) { return v >= 0 && std::isfinite(v); }

}  // namespace

bool LocalizerOptions::IsValid(std::string* why) const {
  auto fail = [&](const std::string& m) {
    if (why) *why = m;
    return false;
  };
  // Zero (or NaN for the declination) means "from the log header".
  if (!(gravity_mps2 == 0 || (gravity_mps2 >= 1 && gravity_mps2 <= 100)))
    return fail("gravity_mps2 must be 0 (from the log) or in [1, 100]");
  if (!(water_density_kgpm3 == 0 || (water_density_kgpm3 >= 500 && water_density_kgpm3 <= 2000)))
    return fail("water_density_kgpm3 must be 0 (from the log) or in [500, 2000]");
  if (!NonNegative(atmosphere_pa)) return fail("atmosphere_pa must be finite and >= 0");
  if (!(std::isnan(declination_deg) || (declination_deg >= -180 && declination_deg <= 180)))
    return fail("declination_deg must be NaN (from the log) or in [-180, 180]");
  if (!NonNegative(align_s)) return fail("align_s must be finite and >= 0");
  if (!Positive(gyro_arw_rad_per_sqrt_s)) return fail("gyro_arw_rad_per_sqrt_s must be > 0");
  if (!Positive(accel_vrw_mps_per_sqrt_s)) return fail("accel_vrw_mps_per_sqrt_s must be > 0");
  if (!Positive(gyro_bias_rw_radps_per_sqrt_s))
    return fail("gyro_bias_rw_radps_per_sqrt_s must be > 0");
  if (!Positive(accel_bias_rw_mps2_per_sqrt_s))
    return fail("accel_bias_rw_mps2_per_sqrt_s must be > 0");
  if (!Positive(gyro_bias_sigma0_radps)) return fail("gyro_bias_sigma0_radps must be > 0");
  if (!Positive(accel_bias_sigma0_mps2)) return fail("accel_bias_sigma0_mps2 must be > 0");
  if (!Positive(mag_sigma_rad)) return fail("mag_sigma_rad must be > 0");
  if (!Positive(mag_rate_hz)) return fail("mag_rate_hz must be > 0");
  if (!NonNegative(usbl_sigma_floor_m)) return fail("usbl_sigma_floor_m must be finite and >= 0");
  if (!NonNegative(dvl_sigma_floor_mps)) return fail("dvl_sigma_floor_mps must be finite and >= 0");
  if (!NonNegative(pressure_sigma_pa))
    return fail("pressure_sigma_pa must be finite and >= 0 (0 = 300 Pa)");
  if (!Positive(zupt_sigma_mps)) return fail("zupt_sigma_mps must be > 0");
  // As `strata localize --gate-for` (0.5 < P < 1).
  if (!(gate_probability > 0.5 && gate_probability < 1))
    return fail("gate_probability must be in (0.5, 1)");
  for (const auto& [source, p] : gate_probability_by_source) {
    if (source.empty()) return fail("gate_probability_by_source: a source name is empty");
    if (!(p > 0.5 && p < 1))
      return fail("gate_probability_by_source[" + source + "] must be in (0.5, 1)");
  }
  if (!(node_interval_s > 0 && node_interval_s <= 10))
    return fail("node_interval_s must be in (0, 10]");
  return true;
}

bool ScanPrepOptions::IsValid(std::string* why) const {
  auto fail = [&](const char* m) {
    if (why) *why = m;
    return false;
  };
  if (!NonNegative(min_range_m)) return fail("min_range_m must be finite and >= 0");
  if (!(max_range_m > min_range_m)) return fail("max_range_m must be greater than min_range_m");
  if (!(max_abs_across_deg > 0 && max_abs_across_deg <= 180))
    return fail("max_abs_across_deg must be in (0, 180]");
  if (!NonNegative(min_echo_snr)) return fail("min_echo_snr must be finite and >= 0");
  if (!boresight_rad.allFinite()) return fail("boresight_rad must be finite");
  return true;
}

bool ConsistencyOptions::IsValid(std::string* why) const {
  auto fail = [&](const std::string& m) {
    if (why) *why = m;
    return false;
  };
  // The ranges of `strata eval consistency` (--cell, --turn, --min-points, --max-slope).
  if (!(cell_m >= 0.02 && cell_m <= 100)) return fail("cell_m must be in [0.02, 100]");
  if (!(pass_turn_deg >= 1 && pass_turn_deg <= 179))
    return fail("pass_turn_deg must be in [1, 179]");
  if (!NonNegative(min_pass_length_m)) return fail("min_pass_length_m must be finite and >= 0");
  if (!(min_points >= 3 && min_points <= 100000)) return fail("min_points must be in [3, 100000]");
  if (!(max_slope > 0)) return fail("max_slope must be > 0");
  if (std::string nested; !prep.IsValid(&nested)) return fail("prep: " + nested);
  return true;
}

bool SlamOptions::IsValid(std::string* why) const {
  auto fail = [&](const std::string& m) {
    if (why) *why = m;
    return false;
  };
  // The ranges of `strata slam` (--node-spacing, --voxel, --max-dist, --iterations, and
  // the sigmas and Huber threshold positive).
  if (!(node_spacing_s >= 0.1 && node_spacing_s <= 600))
    return fail("node_spacing_s must be in [0.1, 600]");
  if (!(voxel_m >= 0.02 && voxel_m <= 10)) return fail("voxel_m must be in [0.02, 10]");
  if (!(max_corr_dist_m >= 0.01 && max_corr_dist_m <= 100))
    return fail("max_corr_dist_m must be in [0.01, 100]");
  if (!(normal_neighbours >= 5)) return fail("normal_neighbours must be >= 5");
  if (!Positive(huber_m)) return fail("huber_m must be > 0");
  if (!Positive(point_sigma_m)) return fail("point_sigma_m must be > 0");
  if (!Positive(outlier_gate)) return fail("outlier_gate must be > 0");
  if (!(iterations >= 1 && iterations <= 100)) return fail("iterations must be in [1, 100]");
  if (!NonNegative(min_update_m)) return fail("min_update_m must be finite and >= 0");
  if (!Positive(odo_sigma_pos_m)) return fail("odo_sigma_pos_m must be > 0");
  if (!Positive(odo_sigma_rot_rad)) return fail("odo_sigma_rot_rad must be > 0");
  if (!((default_sigma.pos_m.array() > 0).all() && default_sigma.pos_m.allFinite()))
    return fail("default_sigma.pos_m must be > 0");
  if (!((default_sigma.rot_rad.array() > 0).all() && default_sigma.rot_rad.allFinite()))
    return fail("default_sigma.rot_rad must be > 0");
  if (!Positive(min_sigma_pos_m)) return fail("min_sigma_pos_m must be > 0");
  if (!Positive(min_sigma_rot_rad)) return fail("min_sigma_rot_rad must be > 0");
  for (size_t i = 0; i < prior_sigmas.size(); ++i) {
    const PoseSigma& s = prior_sigmas[i];
    if (!(std::isfinite(s.t_s) && (i == 0 || s.t_s >= prior_sigmas[i - 1].t_s)))
      return fail("prior_sigmas[" + std::to_string(i) + "].t_s must be finite, in time order");
    if (!((s.pos_m.array() >= 0).all() && s.pos_m.allFinite() && (s.rot_rad.array() >= 0).all() &&
          s.rot_rad.allFinite()))
      return fail("prior_sigmas[" + std::to_string(i) + "] must have finite sigmas >= 0");
  }
  if (std::string nested; !consistency.IsValid(&nested)) return fail("consistency: " + nested);
  if (estimate_boresight && !(boresight_sigma_rad > 0 && boresight_sigma_rad < 1))
    return fail("boresight_sigma_rad must be in (0, 1) with estimate_boresight");
  return true;
}

bool IcpOptions::IsValid(std::string* why) const {
  auto fail = [&](const char* m) {
    if (why) *why = m;
    return false;
  };
  if (!(max_iterations >= 1)) return fail("max_iterations must be >= 1");
  if (!Positive(max_correspondence_m)) return fail("max_correspondence_m must be > 0");
  if (!Positive(huber_m)) return fail("huber_m must be > 0");
  // A plane needs three neighbours.
  if (!(normal_neighbours >= 3)) return fail("normal_neighbours must be >= 3");
  if (!(degenerate_ratio >= 0 && degenerate_ratio < 1))
    return fail("degenerate_ratio must be in [0, 1)");
  if (!NonNegative(converged_m)) return fail("converged_m must be finite and >= 0");
  if (!(min_correspondences >= 1)) return fail("min_correspondences must be >= 1");
  return true;
}

bool MapRegistrationOptions::IsValid(std::string* why) const {
  auto fail = [&](const char* m) {
    if (why) *why = m;
    return false;
  };
  // The ranges of `strata ingest --register-window`, --register-min-weight,
  // --register-sigma, --register-walk.
  if (!(window_pings >= 1 && window_pings <= 10000))
    return fail("window_pings must be in [1, 10000]");
  if (!(iterations >= 1)) return fail("iterations must be >= 1");
  if (!(min_weight >= 0 && std::isfinite(min_weight)))
    return fail("min_weight must be finite and >= 0");
  if (!Positive(max_abs_sdf_m)) return fail("max_abs_sdf_m must be > 0");
  if (!Positive(huber_m)) return fail("huber_m must be > 0");
  if (!Positive(point_sigma_m)) return fail("point_sigma_m must be > 0");
  if (!(min_points >= 1)) return fail("min_points must be >= 1");
  if (!Positive(gate_chi2)) return fail("gate_chi2 must be > 0");
  if (!Positive(q_pos_m)) return fail("q_pos_m must be > 0");
  if (!NonNegative(q_rot_rad)) return fail("q_rot_rad must be finite and >= 0");
  return true;
}

bool IngestOptions::IsValid(std::string* why) const {
  auto fail = [&](const std::string& m) {
    if (why) *why = m;
    return false;
  };
  if (log_path.empty()) return fail("log_path must not be empty");
  if (store_dir.empty()) return fail("store_dir must not be empty");
  // The ranges of `strata ingest --version-every` and --weight.
  if (!(version_every_s >= 0)) return fail("version_every_s must be >= 0");
  if (!(batch_pings >= 1)) return fail("batch_pings must be >= 1");
  if (!(weight > 0 && std::isfinite(weight))) return fail("weight must be > 0");
  if (std::string nested; !prep.IsValid(&nested)) return fail("prep: " + nested);
  if (register_to_map) {
    if (std::string nested; !registration.IsValid(&nested)) return fail("registration: " + nested);
  }
  if (!Positive(default_sigma_pos_m)) return fail("default_sigma_pos_m must be > 0");
  if (!Positive(default_sigma_rot_rad)) return fail("default_sigma_rot_rad must be > 0");
  return true;
}

}  // namespace strata::ingest
