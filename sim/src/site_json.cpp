#include "site_json.h"

#include "sensors.h"
#include "strata/sim/truth_io.h"
#include "strata/sim/vehicle.h"

namespace strata::sim {
namespace {

using nlohmann::json;

json MountJson(const Mount& m) {
  const auto& q = m.q_body_sensor;
  return {
      {"t_body_sensor_m", {m.t_body_sensor_m.x(), m.t_body_sensor_m.y(), m.t_body_sensor_m.z()}},
      {"q_body_sensor_xyzw", {q.x(), q.y(), q.z(), q.w()}}};
}

json ConfigJson(const SimOptions& c) {
  return {{"imu",
           {{"rate_hz", c.imu.rate_hz},
            {"gyro_arw_deg_per_sqrt_h", c.imu.gyro_arw_deg_per_sqrt_h},
            {"gyro_bias_instability_deg_per_h", c.imu.gyro_bias_instability_deg_per_h},
            {"gyro_turn_on_bias_deg_per_s", c.imu.gyro_turn_on_bias_deg_per_s},
            {"accel_vrw_mps_per_sqrt_h", c.imu.accel_vrw_mps_per_sqrt_h},
            {"accel_bias_instability_ug", c.imu.accel_bias_instability_ug},
            {"accel_turn_on_bias_mg", c.imu.accel_turn_on_bias_mg},
            {"bias_correlation_s", c.imu.bias_correlation_s},
            {"mag_rate_hz", c.imu.mag_rate_hz},
            {"mag_sigma_ut", c.imu.mag_sigma_ut},
            {"mag_hard_iron_ut", c.imu.mag_hard_iron_ut}}},
          {"multibeam",
           {{"rate_hz", c.mbes.rate_hz},
            {"beams", c.mbes.beams},
            {"swath_deg", c.mbes.swath_deg},
            {"beam_width_deg", c.mbes.beam_width_deg},
            {"range_sigma_m", c.mbes.range_sigma_m},
            {"range_sigma_frac", c.mbes.range_sigma_frac},
            {"outlier_frac", c.mbes.outlier_frac},
            {"max_range_m", c.mbes.max_range_m},
            {"max_incidence_deg", c.mbes.max_incidence_deg}}},
          {"usbl",
           {{"rate_hz", c.usbl.rate_hz},
            {"sigma_m", c.usbl.sigma_m},
            {"sigma_frac", c.usbl.sigma_frac},
            {"lost_frac", c.usbl.lost_frac},
            {"burst_s", {c.usbl.burst_min_s, c.usbl.burst_max_s}},
            {"outlier_frac", c.usbl.outlier_frac},
            {"outlier_m", {c.usbl.outlier_min_m, c.usbl.outlier_max_m}}}},
          {"dvl",
           {{"rate_hz", c.dvl.rate_hz},
            {"sigma_frac", c.dvl.sigma_frac},
            {"sigma_mps", c.dvl.sigma_mps},
            {"max_altitude_m", c.dvl.max_altitude_m},
            {"max_incidence_deg", c.dvl.max_incidence_deg},
            {"beam_angle_deg", c.dvl.beam_angle_deg},
            {"dropout_frac", c.dvl.dropout_frac},
            {"outlier_frac", c.dvl.outlier_frac},
            {"outlier_mps", c.dvl.outlier_mps}}},
          {"pressure", {{"rate_hz", c.pressure.rate_hz}, {"sigma_pa", c.pressure.sigma_pa}}},
          {"gnss",
           {{"rate_hz", c.gnss.rate_hz},
            {"sigma_h_m", c.gnss.sigma_h_m},
            {"sigma_v_m", c.gnss.sigma_v_m},
            {"heading_sigma_deg", c.gnss.heading_sigma_deg}}},
          {"noiseless", c.noiseless}};
}

}  // namespace

json SiteJson(const SimOptions& c, const mapping::SiteFrame& frame, double water_level_m,
              const PitSize& pit, const TerrainGrid& terrain, const std::string& terrain_source) {
  json j;
  const auto& o = frame.origin();
  const Mounts truth_mounts = TrueMounts(c.vehicle);
  const Mounts believed = BelievedMounts(truth_mounts, c.misalign_deg, c.misalign_m);
  j["scenario"] = c.scenario;
  j["seed"] = c.seed;
  j["origin"] = {{"lat_deg", o.lat_deg}, {"lon_deg", o.lon_deg}, {"h_m", o.height_m}};
  j["vertical_datum"] = "origin ellipsoidal height; elevation = metres above it";
  j["water_level_m"] = water_level_m;
  j["projected_crs"] = "EPSG:" + std::to_string(UtmEpsg(o.lat_deg, o.lon_deg));
  j["frames"] = {{"map", "ENU at the origin (GeographicLib LocalCartesian), metres"},
                 {"body", "FRD: x forward, y starboard, z down"},
                 {"trajectory", "truth/trajectory.tum: t x y z qx qy qz qw = T_map_body, 100 Hz"}};
  j["pit"] = {{"length_m", pit.length_m}, {"width_m", pit.width_m}, {"depth_m", pit.depth_m}};
  j["terrain_source"] = terrain_source;
  j["terrain_grid"] = {{"x0_m", terrain.x0()},
                       {"y0_m", terrain.y0()},
                       {"cell_m", terrain.cell()},
                       {"nx", terrain.nx()},
                       {"ny", terrain.ny()}};
  j["vehicle"] = c.vehicle;
  for (const auto& [name, m] : truth_mounts) j["extrinsics_true"][name] = MountJson(m);
  for (const auto& [name, m] : believed) j["extrinsics_believed"][name] = MountJson(m);
  j["misalign"] = {{"deg", c.misalign_deg}, {"m", c.misalign_m}};
  j["noise"] = ConfigJson(c);
  const Eigen::Vector3d mag = SiteMagneticFieldNed();
  j["magnetic_field_ned_ut"] = {mag.x(), mag.y(), mag.z()};
  j["water"] = {{"density_kgpm3", c.water.density_kgpm3},
                {"atmosphere_pa", c.water.atmosphere_pa},
                {"gravity_mps2", c.water.gravity_mps2},
                {"ssp_true",
                 {{"depth_m", {0.0, c.water.ssp_knee_m}},
                  {"speed_mps", {c.water.ssp_surface_mps, c.water.ssp_deep_mps}}}},
                {"ssp_logged_offset_mps", c.water.ssp_logged_offset_mps}};
  if (c.vehicle == "hrov") {
    const UsblTransceiver trx;
    j["usbl_transceiver"] = {{"p_map_m", {trx.p_map.x(), trx.p_map.y(), trx.p_map.z()}},
                             {"heading_rad", trx.heading_rad}};
  }
  return j;
}

}  // namespace strata::sim
