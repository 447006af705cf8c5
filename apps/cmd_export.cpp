// strata export tiles | dem (soundings: cmd_soundings.cpp), strata diff
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <memory>
#include <nlohmann/json.hpp>

#include "commands.h"
#include "progress.h"
#include "strata/mapping/dem_pyramid.h"
#include "strata/mapping/diff_products.h"
#include "strata/mapping/store.h"
#include "strata/mapping/volumes.h"

namespace strata::apps {
namespace {

namespace fs = std::filesystem;

struct ExportTilesOptions {
  std::string store_dir, out, layer = "dem", format = "png", encoding = "terrarium";
  int64_t version = 0;  // 0 = latest
  int tile_px = 256;
};

void RunExportTiles(const ExportTilesOptions& o) {
  auto store = Unwrap(mapping::OpenSqliteStore(o.store_dir, mapping::OpenMode::kRead));
  const auto versions = Unwrap(store->Versions());
  if (versions.empty()) throw DataError(o.store_dir + ": the store has no versions yet");
  const int64_t v = o.version > 0 ? o.version : versions.back().id;
  mapping::TsdfVolume volume(store->site().tsdf);
  Unwrap(store->Reconstruct(v, volume));
  if (volume.ActiveVoxels() == 0) throw DataError("version " + std::to_string(v) + " is empty");
  const auto& s = store->site();
  const mapping::SiteFrame frame({s.origin_lat_deg, s.origin_lon_deg, s.origin_h_m});
  const mapping::SiteTiling tiling = mapping::TilingOfVolume(volume, frame, o.tile_px);
  mapping::DemOptions config;
  config.tile_px = o.tile_px;
  if (std::string why; !config.IsValid(&why)) throw CLI::ValidationError(why);
  const auto tiles = mapping::BuildDemPyramid(volume, frame, tiling, config);
  const mapping::DemEncoding enc =
      o.encoding == "mapbox" ? mapping::DemEncoding::kMapbox : mapping::DemEncoding::kTerrarium;
  uint64_t bytes = 0;
  {
    Progress progress("writing tiles", tiles.size(), "tiles");
    uint64_t done = 0;
    for (const auto& [id, tile] : tiles) {
      const fs::path dir = fs::path(o.out) / std::to_string(id.z) / std::to_string(id.x);
      std::error_code ec;
      fs::create_directories(dir, ec);
      if (ec) throw DataError("cannot create " + dir.string() + ": " + ec.message());
      std::string data;
      if (o.format == "png") {
        data = Unwrap(mapping::EncodeDemPng(tile, enc));
      } else if (o.format == "tif") {
        data = Unwrap(mapping::EncodeDemGeoTiff(tile));
      } else {
        data = mapping::EncodeDemF32(tile);
      }
      const fs::path file = dir / (std::to_string(id.y) + "." + o.format);
      std::ofstream f(file, std::ios::binary);
      f.write(data.data(), static_cast<std::streamsize>(data.size()));
      if (!f) throw DataError("cannot write " + file.string());
      bytes += data.size();
      progress.Update(++done);
    }
  }
  std::printf("version %lld: %zu %s tiles (%s), zooms %d-%d, %.1f MB -> %s\n",
              static_cast<long long>(v), tiles.size(), o.format.c_str(),
              o.format == "png" ? o.encoding.c_str() : "float32", tiling.min_zoom,
              tiling.native_zoom, bytes / 1e6, o.out.c_str());
}

struct ExportDemOptions {
  std::string store_dir, out;
  int64_t version = 0;
};

void RunExportDem(const ExportDemOptions& o) {
  auto store = Unwrap(mapping::OpenSqliteStore(o.store_dir, mapping::OpenMode::kRead));
  const auto versions = Unwrap(store->Versions());
  if (versions.empty()) throw DataError(o.store_dir + ": the store has no versions yet");
  const int64_t v = o.version > 0 ? o.version : versions.back().id;
  const auto& s = store->site();
  mapping::TsdfVolume volume(s.tsdf);
  Unwrap(store->Reconstruct(v, volume));
  const mapping::SiteFrame frame({s.origin_lat_deg, s.origin_lon_deg, s.origin_h_m});
  const std::string crs = s.projected_crs.empty() ? "EPSG:32629" : s.projected_crs;
  const auto r = Unwrap(
      mapping::ExportDemCog(mapping::ProductSurface(volume), frame, crs, s.vertical_datum, o.out));
  std::printf("version %lld: %d x %d cells of %.2f m in %s (%lld observed) -> %s\n",
              static_cast<long long>(v), r.width, r.height, r.cell_m, crs.c_str(),
              static_cast<long long>(r.observed), o.out.c_str());
}

struct DiffOptions {
  std::string store_dir, polygon;
  int64_t from = 0, to = 0;
  bool json = false;
  double lod_sigmas = 1.96;
};

void RunDiff(const DiffOptions& o) {
  auto store = Unwrap(mapping::OpenSqliteStore(o.store_dir, mapping::OpenMode::kRead));
  const auto& s = store->site();
  const mapping::SiteFrame frame({s.origin_lat_deg, s.origin_lon_deg, s.origin_h_m});
  std::vector<mapping::Polygon> polygons;
  if (!o.polygon.empty()) polygons = Unwrap(mapping::ReadGeoJsonPolygons(o.polygon, frame));
  mapping::VolumeOptions vo;
  vo.lod_sigmas = o.lod_sigmas;
  if (!polygons.empty()) vo.polygons = &polygons;
  if (std::string why; !vo.IsValid(&why)) throw CLI::ValidationError(why);
  const mapping::VolumeReport r = Unwrap(mapping::DiffVolumes(*store, o.from, o.to, vo));
  if (o.json) {
    const nlohmann::json j = {{"from", o.from},
                              {"to", o.to},
                              {"frame", "site ENU (metric)"},
                              {"cells", r.cells},
                              {"area_m2", r.area_m2},
                              {"cut_m3", r.cut_m3},
                              {"fill_m3", r.fill_m3},
                              {"cut_area_m2", r.cut_area_m2},
                              {"fill_area_m2", r.fill_area_m2},
                              {"net_m3", r.net_m3},
                              {"net_sigma_m3", r.net_sigma_m3},
                              {"lod_sigmas", o.lod_sigmas},
                              {"max_lowering_m", r.max_lowering_m},
                              {"max_raising_m", r.max_raising_m}};
    std::printf("%s\n", j.dump(2).c_str());
    return;
  }
  std::printf("versions %lld -> %lld, %s: %lld cells observed in both, %.1f m^2\n",
              static_cast<long long>(o.from), static_cast<long long>(o.to),
              polygons.empty() ? "whole site" : o.polygon.c_str(), static_cast<long long>(r.cells),
              r.area_m2);
  std::printf("cut  %10.2f m^3 over %8.1f m^2 (beyond %.2f sigma)\n", r.cut_m3, r.cut_area_m2,
              o.lod_sigmas);
  std::printf("fill %10.2f m^3 over %8.1f m^2\n", r.fill_m3, r.fill_area_m2);
  std::printf("net  %10.2f m^3 +- %.2f (1 sigma, cells independent)\n", r.net_m3, r.net_sigma_m3);
  std::printf("largest lowering %.2f m, raising %.2f m\n", r.max_lowering_m, r.max_raising_m);
}

}  // namespace

void RegisterExportCommands(CLI::App& app) {
  auto d = std::make_shared<DiffOptions>();
  auto* diff = app.add_subcommand(
      "diff",
      "Height change and cut/fill volumes between two versions, in the site's metric frame,\n"
      "over cells observed in both (cut and fill beyond a level of detection).");
  diff->add_option("--store", d->store_dir, "store directory")->required();
  diff->add_option("--from", d->from, "version A")->required()->check(CLI::PositiveNumber);
  diff->add_option("--to", d->to, "version B")->required()->check(CLI::PositiveNumber);
  diff->add_option("--polygon", d->polygon, "GeoJSON (Multi)Polygon, WGS84: restrict to it")
      ->check(CLI::ExistingFile);
  diff->add_option("--lod", d->lod_sigmas, "level of detection, in combined sigmas")
      ->check(CLI::NonNegativeNumber)
      ->capture_default_str();
  diff->add_flag("--json", d->json, "print the report as JSON");
  diff->callback([d] { RunDiff(*d); });

  auto* exp = app.add_subcommand("export", "Write map products of a version to files");
  exp->require_subcommand(1);
  auto o = std::make_shared<ExportTilesOptions>();
  auto* tiles = exp->add_subcommand(
      "tiles",
      "The DEM tile pyramid as z/x/y files (WebMercatorQuad, XYZ), for static hosting.\n"
      "png: RGB elevation (terrarium or mapbox encoding; unobserved cells filled from\n"
      "their neighbours); tif: float32 GeoTIFF in EPSG:3857 with elevation, count and\n"
      "uncertainty bands (nodata -9999); f32: raw little-endian float32 (NaN = nodata).");
  tiles->add_option("--store", o->store_dir, "store directory")->required();
  tiles->add_option("--out", o->out, "output directory (z/x/y.EXT below it)")->required();
  tiles->add_option("--layer", o->layer, "layer")
      ->check(CLI::IsMember({"dem"}))
      ->capture_default_str();
  tiles->add_option("--format", o->format, "png | tif | f32")
      ->check(CLI::IsMember({"png", "tif", "f32"}))
      ->capture_default_str();
  tiles->add_option("--encoding", o->encoding, "PNG elevation encoding: terrarium | mapbox")
      ->check(CLI::IsMember({"terrarium", "mapbox"}))
      ->capture_default_str();
  tiles->add_option("--version", o->version, "version id (default: the latest)")
      ->check(CLI::PositiveNumber);
  tiles->add_option("--tile-size", o->tile_px, "cells per tile side")
      ->check(CLI::IsMember({256, 512}))
      ->capture_default_str();
  tiles->callback([o] { RunExportTiles(*o); });
  auto e = std::make_shared<ExportDemOptions>();
  auto* dem = exp->add_subcommand(
      "dem",
      "The site DEM as a Cloud Optimized GeoTIFF in the site's projected CRS: elevation\n"
      "above the site datum, uncertainty and count bands, float32, nodata -9999, overviews.");
  dem->add_option("--store", e->store_dir, "store directory")->required();
  dem->add_option("--out", e->out, "output file (.tif)")->required();
  dem->add_option("--version", e->version, "version id (default: the latest)")
      ->check(CLI::PositiveNumber);
  dem->callback([e] { RunExportDem(*e); });
  AddSoundingsCommand(exp);
}

}  // namespace strata::apps
