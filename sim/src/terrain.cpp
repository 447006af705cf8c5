#include "strata/sim/terrain.h"

#include <gdal_priv.h>

#include <algorithm>
#include <cmath>
#include <memory>
#include <random>

namespace strata::sim {

TerrainGrid::TerrainGrid(double x0_m, double y0_m, double cell_m, int nx, int ny, float fill_m)
    : x0_(x0_m),
      y0_(y0_m),
      cell_(cell_m),
      nx_(nx),
      ny_(ny),
      z_(static_cast<size_t>(nx) * ny, fill_m) {}

double TerrainGrid::Height(double x_m, double y_m) const {
  const double u = std::clamp((x_m - x0_) / cell_, 0.0, nx_ - 1.000001);
  const double v = std::clamp((y_m - y0_) / cell_, 0.0, ny_ - 1.000001);
  const int i = static_cast<int>(u), j = static_cast<int>(v);
  const double fu = u - i, fv = v - j;
  return (1 - fv) * ((1 - fu) * at(i, j) + fu * at(i + 1, j)) +
         fv * ((1 - fu) * at(i, j + 1) + fu * at(i + 1, j + 1));
}

Eigen::Vector3d TerrainGrid::Normal(double x_m, double y_m) const {
  const double h = cell_;
  const double dzdx = (Height(x_m + h, y_m) - Height(x_m - h, y_m)) / (2 * h);
  const double dzdy = (Height(x_m, y_m + h) - Height(x_m, y_m - h)) / (2 * h);
  return Eigen::Vector3d(-dzdx, -dzdy, 1.0).normalized();
}

double TerrainGrid::RemovedVolume(const TerrainGrid& after) const {
  double v = 0;
  for (size_t k = 0; k < z_.size(); ++k) v += std::max(0.0, double(z_[k]) - after.z_[k]);
  return v * cell_ * cell_;
}

namespace {

/// Deterministic lattice hash in [0, 1).
double Hash(int64_t x, int64_t y, uint64_t seed) {
  uint64_t h = seed ^ (static_cast<uint64_t>(x) * 0x9E3779B97F4A7C15ull) ^
               (static_cast<uint64_t>(y) * 0xC2B2AE3D27D4EB4Full);
  h ^= h >> 33;
  h *= 0xFF51AFD7ED558CCDull;
  h ^= h >> 33;
  h *= 0xC4CEB9FE1A85EC53ull;
  h ^= h >> 33;
  return static_cast<double>(h >> 11) * 0x1.0p-53;
}

/// Smooth value noise in [-1, 1] on a lattice of `scale` metres.
double ValueNoise(double x, double y, double scale, uint64_t seed) {
  const double u = x / scale, v = y / scale;
  const double fu = u - std::floor(u), fv = v - std::floor(v);
  const auto i = static_cast<int64_t>(std::floor(u)), j = static_cast<int64_t>(std::floor(v));
  const double su = fu * fu * (3 - 2 * fu), sv = fv * fv * (3 - 2 * fv);
  const double a = Hash(i, j, seed), b = Hash(i + 1, j, seed);
  const double c = Hash(i, j + 1, seed), d = Hash(i + 1, j + 1, seed);
  return 2 * ((1 - sv) * ((1 - su) * a + su * b) + sv * ((1 - su) * c + su * d)) - 1;
}

/// Signed distance to a rounded rectangle of half sizes (hx, hy), corner radius r.
double RoundedRectSdf(double x, double y, double hx, double hy, double r) {
  const double qx = std::fabs(x) - (hx - r), qy = std::fabs(y) - (hy - r);
  const double ox = std::max(qx, 0.0), oy = std::max(qy, 0.0);
  return std::hypot(ox, oy) + std::min(std::max(qx, qy), 0.0) - r;
}

double SmoothStep(double t) {
  t = std::clamp(t, 0.0, 1.0);
  return t * t * (3 - 2 * t);
}

}  // namespace

TerrainGrid MakePit(const PitOptions& p, uint64_t seed) {
  const double sx = p.length_m + 2 * p.margin_m, sy = p.width_m + 2 * p.margin_m;
  const int nx = static_cast<int>(std::ceil(sx / p.cell_m)) + 1;
  const int ny = static_cast<int>(std::ceil(sy / p.cell_m)) + 1;
  TerrainGrid g(-sx / 2, -sy / 2, p.cell_m, nx, ny, 0.0f);
  const double hx = p.length_m / 2, hy = p.width_m / 2;
  // Benches: (benches + 1) faces of equal height at the wall slope; the benches share
  // what is left of 55 % of the inward half-size, the rest is floor.
  const int faces = p.benches + 1;
  const double face_h = p.depth_m / faces;
  const double face_run = face_h / p.wall_slope;
  const double inward_max = std::min(hx, hy);
  const double bench_w =
      std::max(1.0, (0.55 * inward_max - faces * face_run) / std::max(1, p.benches));
  auto profile = [&](double s) {  // elevation below the rim at inward distance s
    double z = 0, at = 0;
    for (int k = 0; k < faces; ++k) {
      z -= face_h * SmoothStep((s - at) / face_run);
      at += face_run + bench_w;
    }
    return z;
  };
  // Ramp: a 6 m wide haul road cut diagonally across the north benches, from the rim
  // (west) down to the floor, at a constant grade; 2 m shoulders blend it in.
  const double s_floor = faces * face_run + p.benches * bench_w;
  const Eigen::Vector2d ramp_a(-0.8 * hx, hy - 2.0), ramp_b(hx - s_floor - 5.0, hy - s_floor - 1.0);
  const double ramp_half_w = 3.0, ramp_shoulder = 2.0;
  std::mt19937_64 rng(seed ^ 0xB0u);
  std::uniform_real_distribution<double> ux(-0.6 * hx, 0.6 * hx), uy(-0.4 * hy, 0.4 * hy);
  std::uniform_real_distribution<double> uh(0.8, 2.0), ur(0.8, 2.0);
  struct Boulder {
    double x, y, h, r;
  };
  std::vector<Boulder> boulders;
  for (int b = 0; b < p.boulders; ++b) {
    const double bx = ux(rng), by = uy(rng), bh = uh(rng), br = ur(rng);
    boulders.push_back({bx, by, bh, br});
  }
  for (int j = 0; j < ny; ++j) {
    for (int i = 0; i < nx; ++i) {
      const double x = g.x0() + i * p.cell_m, y = g.y0() + j * p.cell_m;
      const double s = -RoundedRectSdf(x, y, hx, hy, 12.0);  // inward distance from the rim
      double z = p.rim_elevation_m + (s > 0 ? profile(s) : 0.02 * (-s));  // shore rises outside
      {
        const Eigen::Vector2d q(x, y), ab = ramp_b - ramp_a;
        const double f = std::clamp((q - ramp_a).dot(ab) / ab.squaredNorm(), 0.0, 1.0);
        const double d = (q - (ramp_a + f * ab)).norm();
        if (s > 0 && d < ramp_half_w + ramp_shoulder) {
          const double ramp_z = p.rim_elevation_m - p.depth_m * f;
          const double w = 1.0 - SmoothStep((d - ramp_half_w) / ramp_shoulder);
          z = w * ramp_z + (1 - w) * z;
        }
      }
      double n = 0, amp = 1, scale = 8;  // 4 octaves of value noise: 8, 4, 2, 1 m
      for (int o = 0; o < 4; ++o, amp *= 0.5, scale *= 0.5) {
        n += amp * ValueNoise(x, y, scale, seed + o);
      }
      z += p.roughness_m * n;
      for (const auto& b : boulders) {
        const double d2 = (x - b.x) * (x - b.x) + (y - b.y) * (y - b.y);
        if (d2 < 9 * b.r * b.r) z += b.h * std::exp(-d2 / (b.r * b.r));
      }
      g.at(i, j) = static_cast<float>(std::min(z, p.max_elevation_m));  // stays under water
    }
  }
  return g;
}

Result<TerrainGrid> LoadDemAsPit(const std::string& path, double size_x_m, double size_y_m,
                                 double depth_m, double top_m, double cell_m) {
  GDALAllRegister();
  std::unique_ptr<GDALDataset> ds(
      GDALDataset::Open(path.c_str(), GDAL_OF_RASTER | GDAL_OF_READONLY));
  if (!ds) return MakeError(ErrorCode::kIo, "cannot open terrain '" + path + "' as a raster");
  if (ds->GetRasterCount() < 1) {
    return MakeError(ErrorCode::kInvalidArgument, "terrain '" + path + "' has no band");
  }
  // The DEM must say where it is: without a CRS and a geotransform its cells have no size
  // and the raster is no terrain (a picture, or a GeoTIFF whose georeferencing was lost).
  double gt[6];
  if (ds->GetSpatialRef() == nullptr) {
    return MakeError(ErrorCode::kInvalidArgument,
                     "terrain '" + path +
                         "' has no coordinate reference system (give a GeoTIFF with a CRS and "
                         "a geotransform, e.g. gdal_edit.py -a_srs EPSG:XXXX)");
  }
  if (ds->GetGeoTransform(gt) != CE_None) {
    return MakeError(ErrorCode::kInvalidArgument,
                     "terrain '" + path + "' has no geotransform (cell size and position)");
  }
  auto* band = ds->GetRasterBand(1);
  const int w = ds->GetRasterXSize(), h = ds->GetRasterYSize();
  if (w < 2 || h < 2) {
    return MakeError(ErrorCode::kInvalidArgument, "terrain '" + path + "' is smaller than 2x2");
  }
  std::vector<float> dem(static_cast<size_t>(w) * h);
  if (band->RasterIO(GF_Read, 0, 0, w, h, dem.data(), w, h, GDT_Float32, 0, 0, nullptr) !=
      CE_None) {
    return MakeError(ErrorCode::kIo, "cannot read terrain '" + path + "'");
  }
  int has_nodata = 0;
  const double nodata = band->GetNoDataValue(&has_nodata);
  float lo = INFINITY, hi = -INFINITY;
  for (float& v : dem) {
    if ((has_nodata && v == static_cast<float>(nodata)) || !std::isfinite(v)) {
      v = NAN;
      continue;
    }
    lo = std::min(lo, v);
    hi = std::max(hi, v);
  }
  if (!(hi > lo)) {
    return MakeError(ErrorCode::kInvalidArgument, "terrain '" + path + "' is flat or all nodata");
  }
  const int nx = static_cast<int>(std::ceil(size_x_m / cell_m)) + 1;
  const int ny = static_cast<int>(std::ceil(size_y_m / cell_m)) + 1;
  TerrainGrid g(-size_x_m / 2, -size_y_m / 2, cell_m, nx, ny, static_cast<float>(top_m));
  auto px = [&](int c, int r) { return dem[static_cast<size_t>(h - 1 - r) * w + c]; };
  for (int j = 0; j < ny; ++j) {
    for (int i = 0; i < nx; ++i) {
      // The DEM is stretched over the site; its rows run from the north.
      const double u = double(i) / (nx - 1) * (w - 1), v = double(j) / (ny - 1) * (h - 1);
      const int a = std::min(static_cast<int>(u), w - 2), b = std::min(static_cast<int>(v), h - 2);
      const double fu = u - a, fv = v - b;
      double z = (1 - fv) * ((1 - fu) * px(a, b) + fu * px(a + 1, b)) +
                 fv * ((1 - fu) * px(a, b + 1) + fu * px(a + 1, b + 1));
      if (!std::isfinite(z)) z = hi;  // nodata: high ground
      g.at(i, j) = static_cast<float>(top_m - (hi - z) / (hi - lo) * depth_m);
    }
  }
  return g;
}

double Excavate(TerrainGrid& grid, const Excavation& dig) {
  double removed = 0;
  const double cell2 = grid.cell() * grid.cell();
  for (int j = 0; j < grid.ny(); ++j) {
    for (int i = 0; i < grid.nx(); ++i) {
      const Eigen::Vector2d q(grid.x0() + i * grid.cell(), grid.y0() + j * grid.cell());
      double d = INFINITY;
      for (size_t k = 0; k + 1 < dig.path_m.size(); ++k) {
        const Eigen::Vector2d a = dig.path_m[k], ab = dig.path_m[k + 1] - a;
        const double t = std::clamp((q - a).dot(ab) / ab.squaredNorm(), 0.0, 1.0);
        d = std::min(d, (q - (a + t * ab)).norm());
      }
      const double cut =
          std::clamp(dig.depth_m - (d - dig.width_m / 2) * dig.side_slope, 0.0, dig.depth_m);
      if (cut <= 0) continue;
      const float before = grid.at(i, j);
      grid.at(i, j) = static_cast<float>(before - cut);
      removed += (double(before) - grid.at(i, j)) * cell2;
    }
  }
  return removed;
}

}  // namespace strata::sim
