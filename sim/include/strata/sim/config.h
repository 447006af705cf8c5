/// @file config.h
/// @brief Every rate, noise and failure parameter of the simulator, in one place.
///
/// The defaults are pinned: the accuracy targets of later issues are measured against
/// them. Units in the names; sigmas are 1-sigma.
#pragma once

#include <Eigen/Core>
#include <cstdint>
#include <string>

namespace strata::sim {

struct ImuNoise {
  double rate_hz = 200;
  // ADIS16490-class tactical MEMS unit.
  double gyro_arw_deg_per_sqrt_h = 0.09;         ///< angle random walk
  double gyro_bias_instability_deg_per_h = 1.8;  ///< 1-sigma of the Gauss-Markov bias
  double gyro_turn_on_bias_deg_per_s = 0.005;    ///< constant per run, per axis
  double accel_vrw_mps_per_sqrt_h = 0.008;       ///< velocity random walk
  double accel_bias_instability_ug = 3.6;        ///< micro-g
  double accel_turn_on_bias_mg = 0.5;            ///< milli-g, constant per run, per axis
  double bias_correlation_s = 300;               ///< Gauss-Markov correlation time
  // Magnetometer (in the IMU records, every rate_hz / mag_rate_hz samples).
  double mag_rate_hz = 20;
  double mag_sigma_ut = 0.5;
  double mag_hard_iron_ut = 5.0;  ///< magnitude of the constant body-frame offset
};

struct MultibeamNoise {
  double rate_hz = 10;
  int beams = 256;
  double swath_deg = 120;
  double beam_width_deg = 1.5;  ///< along and across
  double range_sigma_m = 0.02;  ///< plus range_sigma_frac * range
  double range_sigma_frac = 0.002;
  double outlier_frac = 0.03;  ///< half within 2 m of the surface, half along the beam
  double max_range_m = 60;
  double max_incidence_deg = 80;
  bool acoustic_image = false;  ///< also write beams x bins of intensity
};

struct UsblNoise {
  double rate_hz = 1;
  double sigma_m = 0.1;  ///< plus sigma_frac * slant range, per horizontal axis
  double sigma_frac = 0.005;
  double lost_frac = 0.30;  ///< fixes lost, in bursts
  double burst_min_s = 5, burst_max_s = 30;
  double outlier_frac = 0.02;
  double outlier_min_m = 3, outlier_max_m = 15;
};

struct DvlNoise {
  double rate_hz = 5;
  double sigma_frac = 0.003;  ///< of speed, plus sigma_mps, per axis
  double sigma_mps = 0.002;
  double max_altitude_m = 80;
  double max_incidence_deg = 60;
  double beam_angle_deg = 30;  ///< Janus beams from the vertical
  double dropout_frac = 0.02;
  double outlier_frac = 0.01;
  double outlier_mps = 0.3;
};

struct PressureNoise {
  double rate_hz = 10;
  double sigma_pa = 300;  ///< 3 mbar
};

struct GnssNoise {
  double rate_hz = 5;
  double sigma_h_m = 0.02, sigma_v_m = 0.04;
  double heading_sigma_deg = 0.2;  ///< dual-antenna
};

/// Water and sound.
struct WaterOptions {
  double density_kgpm3 = 1000;  ///< a flooded pit is fresh water
  double atmosphere_pa = 101325;
  double gravity_mps2 = 9.80;  ///< local gravity at the site (40.7 N)
  // Sound speed profile: surface speed, falling linearly to deep speed at knee depth.
  double ssp_surface_mps = 1500, ssp_deep_mps = 1480, ssp_knee_m = 10;
  double ssp_logged_offset_mps = 0;  ///< error of the profile the vehicle logs
  /// False with a reason naming the field for a value out of range.
  bool IsValid(std::string* why) const;
};

/// Everything the simulator needs; `Scenario(name)` fills it.
struct SimOptions {
  std::string scenario = "small";
  uint64_t seed = 1;
  double start_time_s = 1.7e9;  ///< UTC epoch of the first record
  double duration_s = 0;        ///< 0 = the whole planned mission
  double origin_lat_deg = 40.7, origin_lon_deg = -8.1, origin_h_m = 52.0;
  std::string vehicle = "asv";  ///< "asv" (surface, GNSS) or "hrov" (USBL, DVL, pressure)
  // Site (parametric pit) or an external DEM.
  double pit_length_m = 40, pit_width_m = 30, pit_depth_m = 10;
  int pit_benches = 1;
  std::string terrain_path;  ///< --terrain: DEM GeoTIFF used instead of the pit
  double water_level_m = 0;  ///< water surface above the datum (the rim is 2 m below it)
  // Survey
  double survey_inset_x_m = 0;  ///< survey box = pit box shrunk by these
  double survey_inset_y_m = 5;
  double turn_out_m = 6;  ///< lines run this far past the box before turning
  double line_spacing_m = 5;
  int cross_lines = 1;
  double speed_mps = 1.2;
  double gnss_outage_s = 0;  ///< outage in the middle of the middle line
  double usbl_outage_s = 0;  ///< hrov: no USBL fixes for this long, centred in the mission
  double hrov_depth_m = 0;   ///< hrov body depth
  // Header errors (--misalign DEG,M): what the vehicle believes vs the truth.
  double misalign_deg = 0, misalign_m = 0;
  ImuNoise imu;
  MultibeamNoise mbes;
  UsblNoise usbl;
  DvlNoise dvl;
  PressureNoise pressure;
  GnssNoise gnss;
  WaterOptions water;
  bool noiseless = false;  ///< all sensor noise, biases and failures off (tests)
  /// False with a reason naming the field ("water: ..." for its own) if out of range.
  bool IsValid(std::string* why) const;
};

/// The named scenario's configuration ("small", "bejanca", "hrov", "excavation").
/// @return false if the name is unknown.
bool ScenarioConfig(const std::string& name, SimOptions& out);

}  // namespace strata::sim
