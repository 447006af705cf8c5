// Sensor models of the simulator (internal): each turns the true kinematics into one
// record in the instrument's own frame, with the noise of config.h.
#pragma once

#include <random>

#include "strata/ingest/sound_speed.h"
#include "strata/log.pb.h"
#include "strata/mapping/site_frame.h"
#include "strata/sim/config.h"
#include "strata/sim/terrain.h"
#include "strata/sim/trajectory.h"
#include "strata/sim/vehicle.h"

namespace strata::sim {

/// First-order Gauss-Markov process per axis with steady-state sigma and correlation time.
class GaussMarkov3 {
 public:
  GaussMarkov3(double sigma, double tau_s, double dt_s, std::mt19937_64& rng);
  const Eigen::Vector3d& Step(std::mt19937_64& rng);

 private:
  double phi_, q_;
  Eigen::Vector3d x_;
};

/// Earth magnetic field at the site in NED, microtesla (IGRF-like for 40.7 N 8.1 W:
/// 44 uT, inclination 55 deg, declination -1.5 deg).
Eigen::Vector3d SiteMagneticFieldNed();

class ImuModel {
 public:
  ImuModel(const ImuNoise& n, double gravity_mps2, bool noiseless, uint64_t seed);
  /// The sample at `now`: like a real IMU, the mean rate and specific force over the
  /// interval since `prev` (delta-angle and delta-velocity divided by the interval).
  void Sample(const Kinematics& prev, const Kinematics& now, double dt_s, bool with_mag,
              proto::Imu* out);
  Eigen::Vector3d gyro_turn_on_bias() const { return gyro_b0_; }
  Eigen::Vector3d accel_turn_on_bias() const { return accel_b0_; }
  Eigen::Vector3d hard_iron_ut() const { return hard_iron_; }

 private:
  ImuNoise n_;
  double g_;
  bool noiseless_;
  std::mt19937_64 rng_;
  Eigen::Vector3d gyro_b0_, accel_b0_, hard_iron_;
  GaussMarkov3 gyro_gm_, accel_gm_;
};

class GnssModel {
 public:
  GnssModel(const GnssNoise& n, const Mount& antenna, bool noiseless, uint64_t seed);
  void Sample(const Kinematics& k, const mapping::SiteFrame& site, proto::Gnss* out);

 private:
  GnssNoise n_;
  Mount m_;
  bool noiseless_;
  std::mt19937_64 rng_;
};

class DvlModel {
 public:
  DvlModel(const DvlNoise& n, const Mount& dvl, bool noiseless, uint64_t seed);
  void Sample(const Kinematics& k, const TerrainGrid& terrain, double sound_speed_mps,
              proto::Dvl* out);

 private:
  DvlNoise n_;
  Mount m_;
  bool noiseless_;
  std::mt19937_64 rng_;
};

/// A USBL transceiver hanging below a ship anchored at the surface.
struct UsblTransceiver {
  Eigen::Vector3d p_map = Eigen::Vector3d(0, -50, -2);
  double heading_rad = 30 * M_PI / 180;
};

class UsblModel {
 public:
  UsblModel(const UsblNoise& n, const Mount& transponder, UsblTransceiver trx, bool noiseless,
            uint64_t seed);
  /// @return false if the fix is lost (no record).
  bool Sample(double t, const Kinematics& k, const mapping::SiteFrame& site,
              const ingest::SoundSpeedProfile& ssp, double water_level_m, proto::Usbl* out);
  const UsblTransceiver& transceiver() const { return trx_; }

 private:
  UsblNoise n_;
  Mount m_;
  UsblTransceiver trx_;
  bool noiseless_;
  std::mt19937_64 rng_;
  double burst_end_ = -1, next_burst_ = 0;
  bool started_ = false;
};

class PressureModel {
 public:
  PressureModel(const PressureNoise& n, const WaterOptions& w, const Mount& sensor, bool noiseless,
                uint64_t seed);
  void Sample(const Kinematics& k, double water_level_m, proto::Pressure* out);

 private:
  PressureNoise n_;
  WaterOptions w_;
  Mount m_;
  bool noiseless_;
  std::mt19937_64 rng_;
};

}  // namespace strata::sim
