#include "strata/mapping/volumes.h"

#include <algorithm>
#include <cmath>
#include <fstream>
#include <functional>
#include <nlohmann/json.hpp>

namespace strata::mapping {

bool Polygon::Contains(const Eigen::Vector2d& p) const {
  // Even-odd rule, crossing test.
  bool in = false;
  const size_t n = ring.size();
  for (size_t i = 0, j = n - 1; i < n; j = i++) {
    const Eigen::Vector2d& a = ring[i];
    const Eigen::Vector2d& b = ring[j];
    if ((a.y() > p.y()) != (b.y() > p.y()) &&
        p.x() < (b.x() - a.x()) * (p.y() - a.y()) / (b.y() - a.y()) + a.x())
      in = !in;
  }
  return in;
}

Result<std::vector<Polygon>> ReadGeoJsonPolygons(const std::string& path, const SiteFrame& frame) {
  std::ifstream in(path);
  if (!in) return MakeError(ErrorCode::kIo, "cannot open " + path);
  nlohmann::json j;
  try {
    j = nlohmann::json::parse(in);
  } catch (const nlohmann::json::exception& e) {
    return MakeError(ErrorCode::kInvalidArgument, path + ": not JSON: " + e.what());
  }
  std::vector<Polygon> out;
  std::string problem;
  auto ring = [&](const nlohmann::json& r) {
    Polygon p;
    if (!r.is_array()) return problem = "a ring is not an array", false;
    for (const auto& c : r) {
      if (!c.is_array() || c.size() < 2 || !c[0].is_number() || !c[1].is_number())
        return problem = "a position is not [lon, lat]", false;
      const double lon = c[0], lat = c[1];
      if (!(std::fabs(lat) <= 90 && std::fabs(lon) <= 180))
        return problem = "a position is outside [-180, 180] x [-90, 90]", false;
      const Eigen::Vector3d e = frame.ToEnu({lat, lon, frame.origin().height_m});
      p.ring.push_back(e.head<2>());
    }
    if (p.ring.size() > 1 && p.ring.front() == p.ring.back()) p.ring.pop_back();
    if (p.ring.size() < 3) return problem = "a ring has fewer than 3 distinct positions", false;
    out.push_back(std::move(p));
    return true;
  };
  std::function<bool(const nlohmann::json&)> geometry = [&](const nlohmann::json& g) -> bool {
    if (!g.is_object() || !g.contains("type")) return problem = "no \"type\"", false;
    const std::string type = g["type"].is_string() ? g["type"].get<std::string>() : "";
    if (type == "FeatureCollection") {
      if (!g.contains("features") || !g["features"].is_array())
        return problem = "FeatureCollection without features", false;
      for (const auto& f : g["features"])
        if (!geometry(f)) return false;
      return true;
    }
    if (type == "Feature") return g.contains("geometry") && geometry(g["geometry"]);
    if (!g.contains("coordinates") || !g["coordinates"].is_array())
      return problem = type + " without coordinates", false;
    const auto& c = g["coordinates"];
    if (type == "Polygon") return !c.empty() && ring(c[0]);  // outer ring; holes ignored
    if (type == "MultiPolygon") {
      for (const auto& poly : c)
        if (!poly.is_array() || poly.empty() || !ring(poly[0])) return false;
      return true;
    }
    return problem = "geometry type '" + type + "' is not a Polygon or MultiPolygon", false;
  };
  if (!geometry(j)) return MakeError(ErrorCode::kInvalidArgument, path + ": " + problem);
  if (out.empty()) return MakeError(ErrorCode::kInvalidArgument, path + ": no polygon");
  return out;
}

VolumeReport ComputeVolumes(const Heightmap& a, const Heightmap& b, const VolumeOptions& o) {
  VolumeReport r;
  const double cell = a.cell_m > 0 ? a.cell_m : b.cell_m;
  r.cell_area_m2 = cell * cell;
  if (a.nx == 0 || b.nx == 0) return r;
  if (std::fabs(a.cell_m - b.cell_m) > 1e-9 * cell) return r;  // not comparable: no cells
  // The common index window.
  const int i0 = std::max(a.i0, b.i0), j0 = std::max(a.j0, b.j0);
  const int i1 = std::min(a.i0 + a.nx, b.i0 + b.nx), j1 = std::min(a.j0 + a.ny, b.j0 + b.ny);
  double var = 0;
  for (int j = j0; j < j1; ++j) {
    for (int i = i0; i < i1; ++i) {
      const size_t ka = static_cast<size_t>(j - a.j0) * a.nx + (i - a.i0);
      const size_t kb = static_cast<size_t>(j - b.j0) * b.nx + (i - b.i0);
      const float za = a.z_m[ka], zb = b.z_m[kb];
      if (std::isnan(za) || std::isnan(zb)) continue;
      if (o.polygons) {
        const Eigen::Vector2d p(i * cell, j * cell);
        if (std::none_of(o.polygons->begin(), o.polygons->end(),
                         [&](const Polygon& poly) { return poly.Contains(p); }))
          continue;
      }
      ++r.cells;
      const double d = double(zb) - za;
      const double sa = o.sounding_sigma_m / std::sqrt(std::max(1.0f, a.weight[ka]));
      const double sb = o.sounding_sigma_m / std::sqrt(std::max(1.0f, b.weight[kb]));
      const double s = std::sqrt(sa * sa + sb * sb);
      var += s * s;
      r.net_m3 += d * r.cell_area_m2;
      r.max_lowering_m = std::max(r.max_lowering_m, -d);
      r.max_raising_m = std::max(r.max_raising_m, d);
      if (std::fabs(d) <= o.lod_sigmas * s) continue;
      if (d < 0) {
        r.cut_m3 += -d * r.cell_area_m2;
        r.cut_area_m2 += r.cell_area_m2;
      } else {
        r.fill_m3 += d * r.cell_area_m2;
        r.fill_area_m2 += r.cell_area_m2;
      }
    }
  }
  r.area_m2 = double(r.cells) * r.cell_area_m2;
  r.net_sigma_m3 = std::sqrt(var) * r.cell_area_m2;
  return r;
}

}  // namespace strata::mapping
