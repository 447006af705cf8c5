/// @file sound_speed.h
/// @brief Acoustic ray tracing through a layered sound speed profile.
///
/// Constant-gradient layers between the profile's samples, in which rays are circular
/// arcs (the standard model of survey software; e.g. Medwin & Clay, Fundamentals of
/// Acoustical Oceanography, ch. 3). Snell's law: sin(beta) / c(z) = p is constant along
/// the ray, beta measured from the vertical. The simulator traces forward with it and
/// ingest inverts travel times with it, so both use one model.
#pragma once

#include <cstddef>
#include <vector>

namespace strata::ingest {

/// Sound speed as a function of depth below the water surface (piecewise linear,
/// constant beyond the first and last samples).
class SoundSpeedProfile {
 public:
  /// `depth_m` strictly increasing, same length as `speed_mps` (> 0), at least one sample.
  /// @throw std::invalid_argument otherwise.
  SoundSpeedProfile(std::vector<double> depth_m, std::vector<double> speed_mps);
  /// 1,500 m/s everywhere.
  SoundSpeedProfile();

  double SpeedAt(double depth_m) const;
  const std::vector<double>& depths() const { return depth_; }
  const std::vector<double>& speeds() const { return speed_; }

 private:
  std::vector<double> depth_, speed_;
};

/// Where a ray is: depth below the surface, horizontal distance from the launch point
/// along its azimuth, one-way travel time.
struct RayPoint {
  double depth_m = 0;
  double horizontal_m = 0;
  double time_s = 0;
};

/// Follows one downward ray from a launch depth and angle; advance in depth only
/// (a downward-going ray never turns in a profile without a speed minimum above it).
/// Cheap, O(1) amortized per step; copyable (to probe ahead). The profile must outlive it.
class RayWalker {
 public:
  /// `beta0_rad`: launch angle from the vertical (0 = straight down), in [0, pi/2).
  RayWalker(const SoundSpeedProfile& profile, double depth0_m, double beta0_rad);
  /// The ray at `depth_m` (>= the last depth asked; >= depth0).
  RayPoint At(double depth_m);
  /// The point reached after one-way time `time_s` (>= the time of the last point asked):
  /// whole layers are skipped, then the depth is solved in the layer (exactly in a
  /// constant-speed layer, by Newton's method in a gradient layer).
  RayPoint AtTime(double time_s);
  /// Angle from the vertical at the last point asked.
  double beta() const { return beta_; }

 private:
  void EnterLayer(std::size_t k);
  const SoundSpeedProfile* ssp_;
  double p_;               // ray parameter sin(beta) / c
  std::size_t layer_ = 0;  // index of the profile sample at the top of the current layer
  RayPoint top_;           // ray at the top of the current layer (or the launch point)
  double c_top_ = 0, g_ = 0, layer_bottom_ = 0;
  double beta_ = 0;
};

/// The point a ray launched at (depth0, beta0) reaches after one-way time `time_s`
/// (e.g. half a two-way travel time): RayWalker(...).AtTime(time_s).
RayPoint PointAtTime(const SoundSpeedProfile& profile, double depth0_m, double beta0_rad,
                     double time_s);

}  // namespace strata::ingest
