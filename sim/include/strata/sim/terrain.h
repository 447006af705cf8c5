/// @file terrain.h
/// @brief The true terrain: a height grid in map ENU, the parametric pit, excavation.
#pragma once

#include <Eigen/Core>
#include <cstdint>
#include <optional>
#include <string>
#include <vector>

#include "strata/result.h"

namespace strata::sim {

/// Elevation z(x, y) in map ENU (metres above the site datum; negative under water) on a
/// regular grid. Cell (i, j) is centred at (x0 + i * cell_m, y0 + j * cell_m).
class TerrainGrid {
 public:
  TerrainGrid() = default;
  TerrainGrid(double x0_m, double y0_m, double cell_m, int nx, int ny, float fill_m);

  double x0() const { return x0_; }
  double y0() const { return y0_; }
  double cell() const { return cell_; }
  int nx() const { return nx_; }
  int ny() const { return ny_; }
  float& at(int i, int j) { return z_[static_cast<size_t>(j) * nx_ + i]; }
  float at(int i, int j) const { return z_[static_cast<size_t>(j) * nx_ + i]; }
  const std::vector<float>& values() const { return z_; }

  /// Bilinear elevation at (x, y); clamped to the grid's edge outside it.
  double Height(double x_m, double y_m) const;
  /// Upward unit normal at (x, y) (central differences of Height).
  Eigen::Vector3d Normal(double x_m, double y_m) const;
  /// Volume of (this - other) where positive, m^3 (material removed from this to other).
  /// Both grids must have the same geometry.
  double RemovedVolume(const TerrainGrid& after) const;

 private:
  double x0_ = 0, y0_ = 0, cell_ = 1;
  int nx_ = 0, ny_ = 0;
  std::vector<float> z_;
};

/// A submerged open-pit mine (all lengths in metres).
struct PitOptions {
  double length_m = 125;          ///< along x (east)
  double width_m = 90;            ///< along y (north)
  double depth_m = 27;            ///< deepest floor below the rim
  double rim_elevation_m = -2.0;  ///< m above the datum (the water level is 0 by default)
  double max_elevation_m = -1.2;  ///< the shore is clamped here (stays under water)
  int benches = 3;                ///< terraces between rim and floor
  double wall_slope = 2.5;        ///< steep wall: rise / run of the bench faces
  double roughness_m = 0.25;      ///< multi-scale floor noise amplitude
  int boulders = 6;
  double margin_m = 25;  ///< flat shelf around the pit in the grid
  double cell_m = 0.25;
  /// False with a reason naming the field for a value out of range.
  bool IsValid(std::string* why) const;
};

/// The parametric pit: rounded-rectangle benches with steep faces, a ramp down the
/// north-east side, rough floor (value noise over 4 octaves), boulders. Deterministic.
TerrainGrid MakePit(const PitOptions& p, uint64_t seed);

/// Resamples a DEM GeoTIFF (any CRS with a geotransform; nodata honoured) into a
/// `size_x` x `size_y` m site grid centred on the DEM, scaling heights so the relief
/// spans `depth_m` and the top sits at `top_m`. Errors: kIo, kInvalidArgument.
Result<TerrainGrid> LoadDemAsPit(const std::string& path, double size_x_m, double size_y_m,
                                 double depth_m, double top_m, double cell_m);

/// A dig by the mining vehicle: material removed along a polyline.
struct Excavation {
  std::vector<Eigen::Vector2d> path_m;  ///< ENU (x, y) polyline
  double depth_m = 2.0;                 ///< depth of the trench floor below the old surface
  double width_m = 4.0;                 ///< floor width
  double side_slope = 1.0;              ///< side walls: rise / run
};

/// Applies `dig` to `grid`; returns the removed volume (m^3) computed on the grid.
double Excavate(TerrainGrid& grid, const Excavation& dig);

}  // namespace strata::sim
