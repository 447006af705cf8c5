/// @file options_valid.cpp
/// @brief IsValid of strata::sim's parameter structs (MotionOptions, PitOptions,
/// WaterOptions, SimOptions), in the style of TsdfOptions's: one rule a line, each written
/// positively inside !( ) so that a NaN fails it.
#include <cmath>
#include <string>
#include <utility>

#include "strata/sim/config.h"
#include "strata/sim/terrain.h"
#include "strata/sim/trajectory.h"

namespace strata::sim {
namespace {

bool Positive(double v) { return v > 0 && std::isfinite(v); }
bool NonNegative(double v) { return v >= 0 && std::isfinite(v); }

/// The simulator's master clock (simulator.cpp's kTickHz): no sensor samples faster.
constexpr double kMaxRateHz = 200;
/// The terrain grid is held in memory as floats.
constexpr double kMaxGridCells = 1e8;

}  // namespace

bool MotionOptions::IsValid(std::string* why) const {
  auto fail = [&](const char* m) {
    if (why) *why = m;
    return false;
  };
  if (!Positive(speed_mps)) return fail("speed_mps must be > 0");
  if (!Positive(turn_radius_m)) return fail("turn_radius_m must be > 0");
  if (!std::isfinite(surface_z_m)) return fail("surface_z_m must be finite");
  if (!NonNegative(depth_m)) return fail("depth_m must be finite and >= 0");
  if (!NonNegative(still_s)) return fail("still_s must be finite and >= 0");
  if (!NonNegative(ramp_s)) return fail("ramp_s must be finite and >= 0");
  if (!NonNegative(roll_amp_rad)) return fail("roll_amp_rad must be finite and >= 0");
  if (!Positive(roll_period_s)) return fail("roll_period_s must be > 0");
  if (!NonNegative(pitch_amp_rad)) return fail("pitch_amp_rad must be finite and >= 0");
  if (!Positive(pitch_period_s)) return fail("pitch_period_s must be > 0");
  if (!NonNegative(heave_amp_m)) return fail("heave_amp_m must be finite and >= 0");
  if (!Positive(heave_period_s)) return fail("heave_period_s must be > 0");
  if (!NonNegative(yaw_amp_rad)) return fail("yaw_amp_rad must be finite and >= 0");
  if (!Positive(yaw_period_s)) return fail("yaw_period_s must be > 0");
  return true;
}

bool PitOptions::IsValid(std::string* why) const {
  auto fail = [&](const char* m) {
    if (why) *why = m;
    return false;
  };
  if (!Positive(length_m)) return fail("length_m must be > 0");
  if (!Positive(width_m)) return fail("width_m must be > 0");
  // Each bench face is depth_m / (benches + 1) high: a zero height divides by zero.
  if (!Positive(depth_m)) return fail("depth_m must be > 0");
  if (!std::isfinite(rim_elevation_m)) return fail("rim_elevation_m must be finite");
  if (!(std::isfinite(max_elevation_m) && max_elevation_m >= rim_elevation_m))
    return fail("max_elevation_m must be finite and >= rim_elevation_m");
  if (!(benches >= 0 && benches <= 100)) return fail("benches must be in [0, 100]");
  if (!Positive(wall_slope)) return fail("wall_slope must be > 0");
  if (!NonNegative(roughness_m)) return fail("roughness_m must be finite and >= 0");
  if (!(boulders >= 0 && boulders <= 10000)) return fail("boulders must be in [0, 10000]");
  if (!NonNegative(margin_m)) return fail("margin_m must be finite and >= 0");
  if (!Positive(cell_m)) return fail("cell_m must be > 0");
  const double cells =
      ((length_m + 2 * margin_m) / cell_m + 2) * ((width_m + 2 * margin_m) / cell_m + 2);
  if (!(cells <= kMaxGridCells)) return fail("cell_m is too small for the grid (over 1e8 cells)");
  return true;
}

bool WaterOptions::IsValid(std::string* why) const {
  auto fail = [&](const char* m) {
    if (why) *why = m;
    return false;
  };
  if (!(density_kgpm3 >= 500 && density_kgpm3 <= 2000))
    return fail("density_kgpm3 must be in [500, 2000]");
  if (!NonNegative(atmosphere_pa)) return fail("atmosphere_pa must be finite and >= 0");
  if (!(gravity_mps2 >= 1 && gravity_mps2 <= 100)) return fail("gravity_mps2 must be in [1, 100]");
  // Sound in water (the localizer takes 1000..2000 m/s from a sound speed record).
  if (!(ssp_surface_mps > 1000 && ssp_surface_mps < 2000))
    return fail("ssp_surface_mps must be in (1000, 2000)");
  if (!(ssp_deep_mps > 1000 && ssp_deep_mps < 2000))
    return fail("ssp_deep_mps must be in (1000, 2000)");
  // The profile's two depths, 0 and the knee, must increase.
  if (!Positive(ssp_knee_m)) return fail("ssp_knee_m must be > 0");
  if (!(ssp_logged_offset_mps >= -200 && ssp_logged_offset_mps <= 200))
    return fail("ssp_logged_offset_mps must be in [-200, 200]");
  return true;
}

bool SimOptions::IsValid(std::string* why) const {
  auto fail = [&](const std::string& m) {
    if (why) *why = m;
    return false;
  };
  if (!NonNegative(start_time_s)) return fail("start_time_s must be finite and >= 0");
  // As `strata simulate --duration` (0 = the whole mission).
  if (!(duration_s >= 0)) return fail("duration_s must be >= 0");
  if (!(origin_lat_deg >= -90 && origin_lat_deg <= 90))
    return fail("origin_lat_deg must be in [-90, 90]");
  if (!(origin_lon_deg >= -180 && origin_lon_deg <= 180))
    return fail("origin_lon_deg must be in [-180, 180]");
  if (!std::isfinite(origin_h_m)) return fail("origin_h_m must be finite");
  if (!(vehicle == "asv" || vehicle == "hrov")) return fail("vehicle must be asv or hrov");
  // The terrain grid is the pit plus a 25 m shore at 0.25 m cells (simulator.cpp): up to
  // 2 km a side it stays under 1e8 cells.
  if (!(pit_length_m > 0 && pit_length_m <= 2000)) return fail("pit_length_m must be in (0, 2000]");
  if (!(pit_width_m > 0 && pit_width_m <= 2000)) return fail("pit_width_m must be in (0, 2000]");
  if (!(pit_depth_m > 0 && pit_depth_m <= 1000)) return fail("pit_depth_m must be in (0, 1000]");
  if (!(pit_benches >= 0 && pit_benches <= 100)) return fail("pit_benches must be in [0, 100]");
  if (!std::isfinite(water_level_m)) return fail("water_level_m must be finite");
  // The survey box (the pit's, shrunk by the insets) must keep an extent: its lawnmower
  // lines need two distinct waypoints.
  if (!(survey_inset_x_m >= 0 && survey_inset_x_m < pit_length_m / 2))
    return fail("survey_inset_x_m must be in [0, pit_length_m / 2)");
  if (!(survey_inset_y_m >= 0 && survey_inset_y_m < pit_width_m / 2))
    return fail("survey_inset_y_m must be in [0, pit_width_m / 2)");
  if (!NonNegative(turn_out_m)) return fail("turn_out_m must be finite and >= 0");
  if (!Positive(line_spacing_m)) return fail("line_spacing_m must be > 0");
  if (!(cross_lines >= 0 && cross_lines <= 1000)) return fail("cross_lines must be in [0, 1000]");
  if (!Positive(speed_mps)) return fail("speed_mps must be > 0");
  // As `strata simulate --gnss-outage` (and --usbl-outage, which only a positive value sets).
  if (!NonNegative(gnss_outage_s)) return fail("gnss_outage_s must be finite and >= 0");
  if (!NonNegative(usbl_outage_s)) return fail("usbl_outage_s must be finite and >= 0");
  if (!NonNegative(hrov_depth_m)) return fail("hrov_depth_m must be finite and >= 0");
  if (!std::isfinite(misalign_deg)) return fail("misalign_deg must be finite");
  if (!std::isfinite(misalign_m)) return fail("misalign_m must be finite");
  // Every sensor samples on the 200 Hz clock, every 200 / rate ticks.
  const std::pair<const char*, double> rates[] = {
      {"imu.rate_hz", imu.rate_hz},   {"imu.mag_rate_hz", imu.mag_rate_hz},
      {"mbes.rate_hz", mbes.rate_hz}, {"usbl.rate_hz", usbl.rate_hz},
      {"dvl.rate_hz", dvl.rate_hz},   {"pressure.rate_hz", pressure.rate_hz},
      {"gnss.rate_hz", gnss.rate_hz}};
  for (const auto& [name, rate] : rates)
    if (!(rate > 0 && rate <= kMaxRateHz)) return fail(std::string(name) + " must be in (0, 200]");
  if (!(mbes.beams >= 1 && mbes.beams <= 4096)) return fail("mbes.beams must be in [1, 4096]");
  if (std::string nested; !water.IsValid(&nested)) return fail("water: " + nested);
  return true;
}

}  // namespace strata::sim
