// Over 400 lines with a reason: one Impl (the read-only store handles, the caches, the
// layer bounds) serves every product; its DEM, mesh and diff look-ups share all of it.
#include "strata/server/tile_service.h"

#include <algorithm>
#include <atomic>
#include <chrono>
#include <condition_variable>
#include <map>

#include "lru_cache.h"
#include "single_flight.h"
#include "strata/huge_pages.h"
#include "strata/mapping/dem_pyramid.h"
#include "strata/mapping/diff_products.h"
#include "strata/mapping/products.h"
#include "strata/mapping/signing.h"
#include "strata/mapping/site_frame.h"

namespace strata::server {
namespace {

using mapping::Digest;

/// The row a tile resolves to at a version: its hash and the version that wrote it.
struct RowRef {
  bool found = false;
  Digest hash{};
};

std::string Hex16(const Digest& d) { return mapping::ToHex(d).substr(0, 32); }

const char* MediaType(DemFormat f) {
  switch (f) {
    case DemFormat::kPng:
      return "image/png";
    case DemFormat::kGeoTiff:
      return "image/tiff";
    case DemFormat::kF32:
      return "application/octet-stream";
  }
  return "application/octet-stream";
}

const char* FormatName(DemFormat f, mapping::DemEncoding e) {
  if (f == DemFormat::kGeoTiff) return "tif";
  if (f == DemFormat::kF32) return "f32";
  return e == mapping::DemEncoding::kMapbox ? "png-mapbox" : "png-terrarium";
}

Blob MakeBlob(std::string bytes, const char* media, const std::string& tag) {
  return {std::make_shared<const std::string>(std::move(bytes)), media, "\"" + tag + "\""};
}

Result<std::string> Encode(const mapping::DemTile& t, DemFormat f, mapping::DemEncoding e) {
  switch (f) {
    case DemFormat::kPng:
      return mapping::EncodeDemPng(t, e);
    case DemFormat::kGeoTiff:
      return mapping::EncodeDemGeoTiff(t);
    case DemFormat::kF32:
      return mapping::EncodeDemF32(t);
  }
  return MakeError(ErrorCode::kInternal, "unknown DEM format");
}

}  // namespace

bool LayerBounds::Serves(const TileId& t) const {
  return t.z >= 0 && t.z <= native_zoom && Inside(t);
}

bool LayerBounds::Inside(const TileId& t) const {
  if (!any || t.z < 0) return false;
  const MercatorRect b = TileBounds(t);
  return b.x0 < mercator.x1 && b.x1 > mercator.x0 && b.y0 < mercator.y1 && b.y1 > mercator.y0;
}

struct TileService::Impl {
  std::string dir;
  ServiceOptions config;
  mapping::SiteSettings site;
  std::string public_pem;
  std::unique_ptr<mapping::SiteFrame> frame;
  double voxel_m = 0.1;

  // The pool of read-only connections.
  std::mutex pool_mu;
  std::condition_variable pool_cv;
  std::vector<std::unique_ptr<mapping::Store>> pool;

  std::atomic<int64_t> latest{0};
  mutable std::mutex bounds_mu;
  std::map<std::string, LayerBounds> bounds;

  LruCache cache;
  std::mutex diff_mu;
  std::map<std::pair<int64_t, int64_t>, DiffReport> diffs;
  /// Diffs and verifications being computed: a request for one of them waits for it
  /// instead of computing it again (a flood of one diff rebuilds its two versions once).
  SingleFlight<std::pair<int64_t, int64_t>, Result<DiffReport>> diff_flight;
  SingleFlight<int64_t, mapping::VerifyReport> verify_flight;  ///< by the latest version
  /// The last verification: its answer stands for a second after it finished if no version
  /// came since (a burst of verify requests is answered by one run, not one per request).
  std::mutex verify_mu;
  int64_t verified_latest = -1;
  std::chrono::steady_clock::time_point verified_at;
  mapping::VerifyReport verified;

  explicit Impl(size_t cache_bytes) : cache(cache_bytes) {}

  /// A store connection for the duration of `f(store)`.
  template <class F>
  auto WithStore(F&& f) {
    std::unique_ptr<mapping::Store> s;
    {
      std::unique_lock lock(pool_mu);
      pool_cv.wait(lock, [&] { return !pool.empty(); });
      s = std::move(pool.back());
      pool.pop_back();
    }
    struct Return {
      Impl* impl;
      std::unique_ptr<mapping::Store>& s;
      ~Return() {
        std::lock_guard lock(impl->pool_mu);
        impl->pool.push_back(std::move(s));
        impl->pool_cv.notify_one();
      }
    } ret{this, s};
    return f(*s);
  }

  Result<void> CheckVersion(int64_t v) const {
    if (v < 1 || v > latest.load())
      return MakeError(ErrorCode::kNotFound, "no version " + std::to_string(v) + " (latest is " +
                                                 std::to_string(latest.load()) + ")");
    return {};
  }

  /// The row of a tile at a version: cached forever (a version's tiles never change).
  Result<RowRef> Resolve(const std::string& layer, const TileId& id, int64_t version,
                         std::string* data) {
    const std::string key = "row:" + layer + "/" + id.ToString() + "@" + std::to_string(version);
    if (auto hit = cache.Get(key)) {
      RowRef r;
      r.found = !hit->empty();
      if (r.found) std::copy(hit->begin(), hit->end(), r.hash.begin());
      return r;
    }
    auto row = WithStore([&](mapping::Store& s) { return s.Tile(layer, id, version); });
    if (!row) return row.error();
    RowRef r;
    r.found = row->has_value();
    if (r.found) {
      r.hash = (*row)->hash;
      if (data) *data = std::move((*row)->data);
    }
    cache.Put(key, std::make_shared<const std::string>(
                       r.found ? std::string(r.hash.begin(), r.hash.end()) : std::string()));
    return r;
  }

  /// The decoded DEM tile of a row (cached by its hash); nullptr where there is none.
  Result<std::shared_ptr<const mapping::DemTile>> DemCells(const TileId& id, int64_t version) {
    std::string data;
    auto ref = Resolve("dem", id, version, &data);
    if (!ref) return ref.error();
    if (!ref->found) return std::shared_ptr<const mapping::DemTile>();
    const std::string key = "cells:" + mapping::ToHex(ref->hash);
    if (auto hit = cache.GetObject<mapping::DemTile>(key)) return hit;
    if (data.empty()) {
      auto row = WithStore([&](mapping::Store& s) { return s.Tile("dem", id, version); });
      if (!row) return row.error();
      if (!*row) return MakeError(ErrorCode::kCorrupt, "tile row " + id.ToString() + " vanished");
      data = std::move((*row)->data);
    }
    auto t = mapping::UnpackDemTile(id, data);
    if (!t) return t.error();
    auto shared = std::make_shared<const mapping::DemTile>(std::move(*t));
    cache.PutObject(key, shared, shared->z_m.size() * 12);
    return shared;
  }

  void RefreshBounds(mapping::Store& s) {
    const mapping::DemZooms z0 = mapping::DemZoomsOf(*frame, voxel_m, nullptr);
    auto extent = s.TileExtent("dem", z0.native);
    LayerBounds b;
    if (extent && *extent) {
      const TileRange& r = **extent;
      const mapping::DemZooms z = mapping::DemZoomsOf(*frame, voxel_m, &r);
      b.any = true;
      b.native_zoom = z.native;
      b.min_zoom = z.min;
      const MercatorRect a = TileBounds({r.z, r.x0, r.y1});
      const MercatorRect c = TileBounds({r.z, r.x1, r.y0});
      b.mercator = {a.x0, a.y0, c.x1, c.y1};
      MercatorToLonLat(b.mercator.x0, b.mercator.y0, b.west, b.south);
      MercatorToLonLat(b.mercator.x1, b.mercator.y1, b.east, b.north);
    }
    // Mesh tiles cover the DEM's footprint at the zooms near the native one that have them.
    LayerBounds m = b;
    m.any = false;
    for (int z = b.native_zoom; b.any && z >= b.min_zoom; --z) {
      auto e = s.TileExtent("mesh", z);
      if (!e || !*e) break;
      m.any = true;
      m.min_zoom = z;
    }
    std::lock_guard lock(bounds_mu);
    bounds["dem"] = b;
    bounds["mesh"] = m;
  }
};

TileService::TileService(std::unique_ptr<Impl> impl) : impl_(std::move(impl)) {}
size_t TileService::cache_bytes() const { return impl_->cache.bytes(); }
size_t TileService::cache_entries() const { return impl_->cache.entries(); }
TileService::~TileService() = default;

Result<std::unique_ptr<TileService>> TileService::Open(const std::string& dir,
                                                       const ServiceOptions& config) {
  if (std::string why; !config.IsValid(&why))
    return MakeError(ErrorCode::kInvalidArgument, "service config: " + why);
  auto impl = std::make_unique<Impl>(config.cache_bytes);
  impl->dir = dir;
  impl->config = config;
  for (int i = 0; i < std::max(1, config.store_handles); ++i) {
    auto s = mapping::OpenSqliteStore(dir, mapping::OpenMode::kRead);
    if (!s) return s.error();
    impl->pool.push_back(std::move(*s));
  }
  impl->site = impl->pool.front()->site();
  impl->public_pem = impl->pool.front()->public_key_pem();
  impl->voxel_m = impl->site.tsdf.voxel_m;
  impl->frame = std::make_unique<mapping::SiteFrame>(mapping::Geodetic{
      impl->site.origin_lat_deg, impl->site.origin_lon_deg, impl->site.origin_h_m});
  std::unique_ptr<TileService> service(new TileService(std::move(impl)));
  if (auto r = service->Poll(); !r) return r.error();
  return service;
}

const mapping::SiteSettings& TileService::site() const { return impl_->site; }
std::string TileService::public_key_pem() const { return impl_->public_pem; }
int64_t TileService::latest() const { return impl_->latest.load(); }

LayerBounds TileService::Bounds(const std::string& layer) const {
  std::lock_guard lock(impl_->bounds_mu);
  auto it = impl_->bounds.find(layer);
  return it == impl_->bounds.end() ? LayerBounds{} : it->second;
}

Result<std::vector<mapping::VersionRecord>> TileService::Poll() {
  return impl_->WithStore([&](mapping::Store& s) -> Result<std::vector<mapping::VersionRecord>> {
    auto id = s.LatestId();
    if (!id) return id.error();
    const int64_t before = impl_->latest.load();
    if (*id == before && before > 0) return std::vector<mapping::VersionRecord>();
    auto all = s.Versions();
    if (!all) return all.error();
    // The latest is the newest version read here (a commit may have landed after
    // LatestId), so that no version is announced twice.
    const int64_t newest = all->empty() ? 0 : all->back().id;
    std::vector<mapping::VersionRecord> fresh;
    for (auto& v : *all)
      if (v.id > before) fresh.push_back(std::move(v));
    impl_->RefreshBounds(s);
    impl_->latest.store(newest);
    return fresh;
  });
}

Result<std::vector<mapping::VersionRecord>> TileService::Versions(int64_t after, int limit) const {
  auto all = impl_->WithStore([](mapping::Store& s) { return s.Versions(); });
  if (!all) return all.error();
  std::vector<mapping::VersionRecord> out;
  for (auto& v : *all) {
    if (v.id <= after || v.id > latest()) continue;
    if (static_cast<int>(out.size()) >= limit) break;
    out.push_back(std::move(v));
  }
  return out;
}

Result<mapping::VersionRecord> TileService::Version(int64_t id) const {
  if (auto r = impl_->CheckVersion(id); !r) return r.error();
  auto v = Versions(id - 1, 1);
  if (!v) return v.error();
  if (v->empty() || v->front().id != id)
    return MakeError(ErrorCode::kNotFound, "no version " + std::to_string(id));
  return v->front();
}

Result<std::vector<mapping::Store::RowInfo>> TileService::Changes(int64_t id) const {
  if (auto r = impl_->CheckVersion(id); !r) return r.error();
  return impl_->WithStore([&](mapping::Store& s) { return s.TilesOfVersion(id, false); });
}

Result<std::optional<Blob>> TileService::DemTile(const TileId& id, DemFormat format,
                                                 mapping::DemEncoding encoding,
                                                 int64_t version) const {
  if (auto r = impl_->CheckVersion(version); !r) return r.error();
  if (!Bounds("dem").Serves(id)) return std::optional<Blob>();  // no look-up, nothing cached
  std::string data;
  auto ref = impl_->Resolve("dem", id, version, &data);
  if (!ref) return ref.error();
  const std::string fmt = FormatName(format, encoding);
  // A tile inside the bounds without a row is served whole, as nothing observed.
  const std::string tag =
      ref->found ? Hex16(ref->hash) + "-" + fmt : "empty-" + id.ToString() + "-" + fmt;
  const std::string key = "blob:" + tag;
  if (auto hit = impl_->cache.Get(key))
    return std::optional<Blob>(Blob{hit, MediaType(format), "\"" + tag + "\""});
  std::shared_ptr<const mapping::DemTile> cells;
  if (ref->found) {
    auto c = impl_->DemCells(id, version);
    if (!c) return c.error();
    cells = *c;
  } else {
    cells = std::make_shared<const mapping::DemTile>(mapping::DemTile::Empty(id));
  }
  auto bytes = Encode(*cells, format, encoding);
  if (!bytes) return bytes.error();
  Blob b = MakeBlob(std::move(*bytes), MediaType(format), tag);
  impl_->cache.Put(key, b.data);
  return std::optional<Blob>(std::move(b));
}

Result<std::optional<Blob>> TileService::MeshTile(const TileId& id, int64_t version) const {
  if (auto r = impl_->CheckVersion(version); !r) return r.error();
  // Outside the footprint and the zooms that have mesh tiles there is no row to look up,
  // and nothing is cached for it (the probe filled the cache with random coordinates).
  const LayerBounds mesh = Bounds("mesh");
  if (!mesh.Serves(id) || id.z < mesh.min_zoom) return std::optional<Blob>();
  std::string data;
  auto ref = impl_->Resolve("mesh", id, version, &data);
  if (!ref) return ref.error();
  if (!ref->found) return std::optional<Blob>();
  const std::string tag = Hex16(ref->hash) + "-glb";
  const std::string key = "blob:" + tag;
  if (auto hit = impl_->cache.Get(key))
    return std::optional<Blob>(Blob{hit, "model/gltf-binary", "\"" + tag + "\""});
  if (data.empty()) {
    auto row = impl_->WithStore([&](mapping::Store& s) { return s.Tile("mesh", id, version); });
    if (!row) return row.error();
    if (!*row) return std::optional<Blob>();
    data = std::move((*row)->data);
  }
  Blob b = MakeBlob(std::move(data), "model/gltf-binary", tag);
  impl_->cache.Put(key, b.data);
  return std::optional<Blob>(std::move(b));
}

Result<std::optional<Blob>> TileService::DiffTile(const TileId& id, DiffFormat format, int64_t from,
                                                  int64_t to) const {
  for (int64_t v : {from, to})
    if (auto r = impl_->CheckVersion(v); !r) return r.error();
  if (!Bounds("dem").Serves(id)) return std::optional<Blob>();
  auto ra = impl_->Resolve("dem", id, from, nullptr);
  if (!ra) return ra.error();
  auto rb = impl_->Resolve("dem", id, to, nullptr);
  if (!rb) return rb.error();
  auto tag_of = [&](const RowRef& r) { return r.found ? Hex16(r.hash) : std::string("none"); };
  const char* fmt = format == DiffFormat::kPng ? "png" : "f32";
  std::string tag = "diff-" + id.ToString() + "-" + tag_of(*ra) + "-" + tag_of(*rb) + "-" + fmt;
  std::replace(tag.begin(), tag.end(), '/', '.');
  const char* media = format == DiffFormat::kPng ? "image/png" : "application/octet-stream";
  const std::string key = "blob:" + tag;
  if (auto hit = impl_->cache.Get(key))
    return std::optional<Blob>(Blob{hit, media, "\"" + tag + "\""});
  auto a = impl_->DemCells(id, from);
  if (!a) return a.error();
  auto b = impl_->DemCells(id, to);
  if (!b) return b.error();
  auto bytes = mapping::EncodeDiffTile(id, a->get(), b->get(), format);
  if (!bytes) return bytes.error();
  Blob blob = MakeBlob(std::move(*bytes), media, tag);
  impl_->cache.Put(key, blob.data);
  return std::optional<Blob>(std::move(blob));
}

Result<DiffReport> TileService::Diff(int64_t from, int64_t to) const {
  for (int64_t v : {from, to})
    if (auto r = impl_->CheckVersion(v); !r) return r.error();
  const std::pair<int64_t, int64_t> key{from, to};
  {
    std::lock_guard lock(impl_->diff_mu);
    if (auto it = impl_->diffs.find(key); it != impl_->diffs.end()) return it->second;
  }
  return impl_->diff_flight.Get(key, [&]() -> Result<DiffReport> {
    const int native_zoom = Bounds("dem").native_zoom;
    auto r = impl_->WithStore(
        [&](mapping::Store& s) { return mapping::DiffVersions(s, from, to, native_zoom); });
    ReturnFreeMemory();  // the two versions it rebuilt are gone: their memory back
    if (!r) return r.error();
    std::lock_guard lock(impl_->diff_mu);
    if (impl_->diffs.size() >= impl_->config.diff_cache_entries)
      impl_->diffs.erase(impl_->diffs.begin());
    impl_->diffs[key] = *r;
    return r;
  });
}

mapping::VerifyReport TileService::Verify() const {
  auto key = mapping::SiteKey::FromPem(impl_->public_pem);
  if (!key) {
    mapping::VerifyReport r;
    r.ok = false;
    r.problem = "the store's public key does not parse: " + key.error().message;
    return r;
  }
  const int64_t latest = impl_->latest.load();
  {
    std::lock_guard lock(impl_->verify_mu);
    if (impl_->verified_latest == latest &&
        std::chrono::steady_clock::now() - impl_->verified_at < std::chrono::seconds(1))
      return impl_->verified;
  }
  return impl_->verify_flight.Get(latest, [&] {
    auto r = impl_->WithStore([&](mapping::Store& s) { return mapping::VerifyStore(s, *key); });
    ReturnFreeMemory();
    std::lock_guard lock(impl_->verify_mu);
    impl_->verified_latest = latest;
    impl_->verified_at = std::chrono::steady_clock::now();
    impl_->verified = r;
    return r;
  });
}

}  // namespace strata::server
