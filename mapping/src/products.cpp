#include "strata/mapping/products.h"

#include <tbb/parallel_for.h>

#include <algorithm>
#include <array>
#include <cmath>
#include <functional>
#include <map>
#include <optional>
#include <set>

namespace strata::mapping {
namespace {

/// The EPSG:3857 rectangle around map-frame cells [i0, i1] x [j0, j1] (cell edges).
MercatorRect MercatorOfCells(const SiteFrame& frame, const openvdb::CoordBBox& cells, double vs) {
  MercatorRect r{INFINITY, INFINITY, -INFINITY, -INFINITY};
  for (double x : {(cells.min().x() - 0.5) * vs, (cells.max().x() + 0.5) * vs}) {
    for (double y : {(cells.min().y() - 0.5) * vs, (cells.max().y() + 0.5) * vs}) {
      const Geodetic g = frame.ToGeodetic({x, y, 0.0});
      double mx = 0, my = 0;
      LonLatToMercator(g.lon_deg, g.lat_deg, mx, my);
      r.x0 = std::min(r.x0, mx), r.y0 = std::min(r.y0, my);
      r.x1 = std::max(r.x1, mx), r.y1 = std::max(r.y1, my);
    }
  }
  return r;
}

/// The map-frame cells under an EPSG:3857 rectangle, `margin` more on every side.
openvdb::CoordBBox CellsOfMercator(const SiteFrame& frame, const MercatorRect& r, double vs,
                                   int margin, const openvdb::CoordBBox& z_range) {
  double x0 = INFINITY, y0 = INFINITY, x1 = -INFINITY, y1 = -INFINITY;
  for (double mx : {r.x0, r.x1}) {
    for (double my : {r.y0, r.y1}) {
      double lon = 0, lat = 0;
      MercatorToLonLat(mx, my, lon, lat);
      const Eigen::Vector3d p = frame.ToEnu({lat, lon, frame.origin().height_m});
      x0 = std::min(x0, p.x()), y0 = std::min(y0, p.y());
      x1 = std::max(x1, p.x()), y1 = std::max(y1, p.y());
    }
  }
  return {openvdb::Coord(static_cast<int>(std::floor(x0 / vs)) - margin,
                         static_cast<int>(std::floor(y0 / vs)) - margin, z_range.min().z()),
          openvdb::Coord(static_cast<int>(std::ceil(x1 / vs)) + margin,
                         static_cast<int>(std::ceil(y1 / vs)) + margin, z_range.max().z())};
}

MercatorRect RectOfRange(const TileRange& t) {
  const MercatorRect a = TileBounds({t.z, t.x0, t.y1}), b = TileBounds({t.z, t.x1, t.y0});
  return {a.x0, a.y0, b.x1, b.y1};
}

/// One DEM tile of an update: its row in the store, and how this version re-makes it.
struct DemJob {
  TileId id;
  /// Every pixel is re-made, so the store's tile is not needed as the base.
  bool whole = false;
  std::optional<TileRow> cur;  ///< the store's latest row
  DemTile tile;                ///< after this version
  PixelRect dirty;             ///< the pixels this version re-made
  TileRow row;                 ///< the new row
  bool changed = false;        ///< the row differs from the store's
  bool observed = false;       ///< re-made, and with an observed cell
  std::optional<Error> error;
};

/// The rows being made, and the tiles as they will be after this version.
class DemUpdate {
 public:
  DemUpdate(const Store& store, int64_t latest, int px) : store_(store), latest_(latest), px_(px) {}

  /// Makes the tiles of `jobs` (one zoom): reads their rows, then in parallel takes the
  /// store's tile as the base (unless whole), lets `make` re-make pixels of it, and packs
  /// and hashes what changed. Records the new tiles, for Get.
  Result<void> Run(std::vector<DemJob>& jobs, const std::function<void(DemJob&)>& make) {
    for (auto& j : jobs) {
      auto cur = store_.Tile("dem", j.id, latest_);
      if (!cur) return cur.error();
      j.cur = std::move(*cur);
    }
    tbb::parallel_for(size_t{0}, jobs.size(), [&](size_t i) {
      DemJob& j = jobs[i];
      if (!j.whole && j.cur) {
        auto t = DemTileOf(*j.cur);
        if (!t) {
          j.error = t.error();
          return;
        }
        if (t->size != px_) {
          j.error = SizeError(j.id, t->size);
          return;
        }
        j.tile = std::move(*t);
        // A row from before SDT2 holds floats: rounded as a new row will hold them, so
        // that the parents see what the store will.
        if (j.cur->data.compare(0, 4, "SDT1") == 0) QuantizeDemTile(j.tile);
      } else {
        j.tile = DemTile::Empty(j.id, px_);
      }
      make(j);
      if (j.dirty.empty()) return;       // nothing re-made: the store's tile stands
      QuantizeDemTile(j.tile, j.dirty);  // as the row will hold it, for the parents too
      j.row = TileRow{"dem", j.id, 0, {}, {}};
      j.observed = j.tile.AnyObserved();
      if (j.observed) j.row.data = PackDemTile(j.tile);
      j.row.hash = Sha256(j.row.data.data(), j.row.data.size());
      j.changed = j.row.data.empty() ? j.cur.has_value() : !j.cur || j.cur->hash != j.row.hash;
    });
    for (auto& j : jobs) {
      if (j.error) return *j.error;
      if (j.changed) rows_.push_back(std::move(j.row));
      j.cur.reset();
      tiles_[j.id] = std::move(j.tile);
    }
    return {};
  }

  /// The tile after this version (nullptr where nothing is observed).
  Result<const DemTile*> Get(const TileId& id) {
    auto it = tiles_.find(id);
    if (it == tiles_.end()) {
      auto cur = store_.Tile("dem", id, latest_);
      if (!cur) return cur.error();
      DemTile t = DemTile::Empty(id, px_);
      if (*cur) {
        auto u = DemTileOf(**cur);
        if (!u) return u.error();
        if (u->size != px_) return SizeError(id, u->size);
        t = std::move(*u);
        if ((*cur)->data.compare(0, 4, "SDT1") == 0) QuantizeDemTile(t);
      }
      it = tiles_.emplace(id, std::move(t)).first;
    }
    return it->second.AnyObserved() ? &it->second : nullptr;
  }

  std::vector<TileRow> TakeRows() { return std::move(rows_); }

 private:
  Error SizeError(const TileId& id, int size) const {
    return MakeError(ErrorCode::kCorrupt, "DEM tile " + id.ToString() + " in the store is " +
                                              std::to_string(size) + " px, the site's are " +
                                              std::to_string(px_));
  }

  const Store& store_;
  int64_t latest_;
  int px_;
  std::map<TileId, DemTile> tiles_;
  std::vector<TileRow> rows_;
};

/// The map-frame cells (voxel columns) a tile's footprint covers, bounds included.
openvdb::CoordBBox CellsOfTile(const SiteFrame& frame, const TileId& id, double vs) {
  return CellsOfMercator(frame, TileBounds(id), vs, 0, {});
}

/// Adds the row of a tile of `layer` if its bytes differ from the store's latest; true if
/// they did.
Result<bool> OfferRow(const Store& store, int64_t latest, const std::string& layer,
                      const TileId& id, std::string data, std::vector<TileRow>& rows) {
  auto cur = store.Tile(layer, id, latest);
  if (!cur) return cur.error();
  const Digest hash = Sha256(data.data(), data.size());
  const bool changed = data.empty() ? cur->has_value() : !*cur || (*cur)->hash != hash;
  if (changed) rows.push_back({layer, id, 0, hash, std::move(data)});
  return changed;
}

/// The GLB of each tile (empty where no surface), meshed in parallel.
Result<std::vector<std::string>> MeshTiles(const TsdfVolume& volume, const SiteFrame& frame,
                                           const std::vector<TileId>& ids, int native,
                                           const MeshOptions& config) {
  std::vector<std::string> glbs(ids.size());
  std::vector<std::optional<Error>> errors(ids.size());
  tbb::parallel_for(size_t{0}, ids.size(), [&](size_t i) {
    auto m = ExtractMeshTile(volume, frame, ids[i], native, config);
    if (!m) {
      if (m.error().code != ErrorCode::kUnsupported) errors[i] = m.error();
      return;
    }
    if (m->empty()) return;
    auto glb = EncodeMeshGlb(*m, ids[i], config);
    if (!glb) {
      errors[i] = glb.error();
      return;
    }
    glbs[i] = std::move(*glb);
  });
  for (auto& e : errors)
    if (e) return *e;
  return glbs;
}

/// Mesh tiles: the native tiles `ids`, then the parents of those that changed, each
/// meshed from the volume at its own zoom (mesh_tile.h); the rows whose bytes changed.
Result<std::vector<TileRow>> MeshRows(const TsdfVolume& volume, const SiteFrame& frame,
                                      const Store& store, int64_t latest,
                                      const std::vector<TileId>& ids, int native,
                                      const ProductOptions& config) {
  std::vector<TileRow> mesh_rows;
  std::vector<TileId> level = ids;
  for (int k = 0; k < config.mesh_levels && !level.empty(); ++k) {
    auto glbs = MeshTiles(volume, frame, level, native, config.mesh);
    if (!glbs) return glbs.error();
    std::set<TileId> parents;
    for (size_t i = 0; i < level.size(); ++i) {
      auto c = OfferRow(store, latest, "mesh", level[i], std::move((*glbs)[i]), mesh_rows);
      if (!c) return c.error();
      if (*c) parents.insert({level[i].z - 1, level[i].x >> 1, level[i].y >> 1});
    }
    level.assign(parents.begin(), parents.end());
  }
  return mesh_rows;
}

/// One zoom down the pyramid (step 3 of UpdateProducts): each parent at zoom `z` of a
/// tile in `changed` re-made over the cells its changed children changed (a parent cell
/// depends on one child only), or whole from all four children at a zoom new to the
/// pyramid (z < old_min: all of `footprint`); `changed` becomes the parents that changed.
Result<void> UpdateParents(DemUpdate& update, int z, int old_min, const TileRange& footprint,
                           int px, std::map<TileId, PixelRect>& changed) {
  std::map<TileId, std::vector<std::pair<int, PixelRect>>> parents;  // changed children
  for (const auto& [c, dirty] : changed)
    parents[{z, c.x >> 1, c.y >> 1}].push_back({(c.x & 1) | ((c.y & 1) << 1), dirty});
  if (z < old_min) {
    const TileRange all_z = RangeOf(RectOfRange(footprint), z);
    for (int y = all_z.y0; y <= all_z.y1; ++y)
      for (int x = all_z.x0; x <= all_z.x1; ++x) parents[{z, x, y}];
  }
  // The children each parent is made from, looked up before the parallel part (Get
  // reads the store).
  std::vector<DemJob> pjobs;
  std::vector<std::array<const DemTile*, 4>> children;                          // by job
  std::vector<const std::vector<std::pair<int, PixelRect>>*> changed_children;  // by job
  for (const auto& [p, quads] : parents) {
    DemJob j;
    j.id = p;
    std::array<const DemTile*, 4> ch{};
    j.whole = z < old_min || std::count_if(quads.begin(), quads.end(), [&](const auto& q) {
                               return q.second == PixelRect::Whole(px);
                             }) == 4;
    for (int k = 0; k < 4; ++k) {
      if (!j.whole &&
          std::none_of(quads.begin(), quads.end(), [&](const auto& q) { return q.first == k; }))
        continue;
      auto c = update.Get({z + 1, 2 * p.x + (k & 1), 2 * p.y + (k >> 1)});
      if (!c) return c.error();
      ch[k] = *c;
    }
    pjobs.push_back(std::move(j));
    children.push_back(ch);
    changed_children.push_back(&quads);
  }
  const DemTile none = DemTile::Empty({}, px);
  auto pran = update.Run(pjobs, [&](DemJob& j) {
    const size_t i = static_cast<size_t>(&j - pjobs.data());
    const auto& ch = children[i];
    if (j.whole) {
      for (int k = 0; k < 4; ++k)
        if (ch[k]) DownsampleInto(*ch[k], k, PixelRect::Whole(px), j.tile);
      j.dirty = PixelRect::Whole(px);
      return;
    }
    for (const auto& [q, dirty] : *changed_children[i])  // an absent child: nothing observed
      j.dirty.Expand(DownsampleInto(ch[q] ? *ch[q] : none, q, dirty, j.tile));
  });
  if (!pran) return pran.error();
  changed.clear();
  for (const auto& j : pjobs)
    if (j.changed) changed[j.id] = j.dirty;
  return {};
}

}  // namespace

DemZooms DemZoomsOf(const SiteFrame& frame, double voxel_m, const TileRange* native_range,
                    int tile_px) {
  DemZooms z;
  z.native = NativeZoom(frame.origin().lat_deg, voxel_m, tile_px);
  z.min = native_range ? OverviewZoom(RectOfRange(*native_range), z.native) : z.native;
  return z;
}

Result<DemTile> DemTileOf(const TileRow& row) { return UnpackDemTile(row.id, row.data); }

Result<std::vector<TileRow>> UpdateProducts(const TsdfVolume& volume, const ChangeSet& changes,
                                            const SiteFrame& frame, const Store& store,
                                            const ProductOptions& config) {
  if (std::string why; !config.IsValid(&why))
    return MakeError(ErrorCode::kInvalidArgument, "product config: " + why);
  const double vs = volume.config().voxel_m;
  const int px = config.dem.tile_px;
  auto latest = store.LatestId();
  if (!latest) return latest.error();
  const int native = NativeZoom(frame.origin().lat_deg, vs, px);
  auto extent = store.TileExtent("dem", native);
  if (!extent) return extent.error();
  // What changed, or everything for a store without DEM rows (the active bounding box
  // is a walk of the whole tree, which an update spares).
  openvdb::CoordBBox region = *extent ? changes.bbox : volume.sdf()->evalActiveVoxelBoundingBox();
  if (region.empty() || volume.sdf()->tree().empty()) return std::vector<TileRow>();

  // 1. The cells whose product surface may change (the changed columns and the margin
  //    their change reaches), and the native tiles they touch.
  const openvdb::Coord m(config.margin_cells, config.margin_cells, 0);
  region = openvdb::CoordBBox(region.min() - m, region.max() + m);
  const TileRange nat = RangeOf(MercatorOfCells(frame, region, vs), native);
  std::vector<TileId> ids;
  for (int y = nat.y0; y <= nat.y1; ++y)
    for (int x = nat.x0; x <= nat.x1; ++x) ids.push_back({native, x, y});

  // 2. The surface there, from those columns plus the margin again (so that the filters
  //    see whole windows), and the pixels of each native tile it reaches, re-rendered in
  //    parallel over the store's tile.
  const openvdb::CoordBBox cells(region.min() - m, region.max() + m);
  const Heightmap h = ProductSurface(volume, config.dem, &cells);
  const openvdb::Coord one(1, 1, 0);
  const openvdb::CoordBBox inner(region.min() + one, region.max() - one);
  std::vector<DemJob> jobs;
  for (const auto& id : ids) {
    const openvdb::CoordBBox tc = CellsOfTile(frame, id, vs);
    DemJob j;
    j.id = id;
    j.whole = inner.min().x() <= tc.min().x() && tc.max().x() <= inner.max().x() &&
              inner.min().y() <= tc.min().y() && tc.max().y() <= inner.max().y();
    jobs.push_back(std::move(j));
  }
  DemUpdate update(store, *latest, px);
  auto ran = update.Run(
      jobs, [&](DemJob& j) { j.dirty = RenderTilePart(h, frame, region, config.dem, j.tile); });
  if (!ran) return ran.error();
  std::map<TileId, PixelRect> changed;  // tiles of the zoom done, and the pixels they changed
  TileRange footprint = *extent ? **extent : TileRange{native, nat.x1, nat.y1, nat.x0, nat.y0};
  for (const auto& j : jobs) {
    if (j.changed) changed[j.id] = j.dirty;
    if (j.observed) {
      const TileId& id = j.id;
      footprint.x0 = std::min(footprint.x0, id.x), footprint.x1 = std::max(footprint.x1, id.x);
      footprint.y0 = std::min(footprint.y0, id.y), footprint.y1 = std::max(footprint.y1, id.y);
    }
  }
  if (footprint.x0 > footprint.x1) return update.TakeRows();  // nothing observed anywhere
  std::vector<TileRow> mesh_rows;
  if (config.mesh_levels > 0) {
    auto m = MeshRows(volume, frame, store, *latest, ids, native, config);
    if (!m) return m.error();
    mesh_rows = std::move(*m);
  }

  // 3. Down the pyramid: each parent of a changed tile re-made over the cells its changed
  //    children changed (a parent cell depends on one child only). Where the footprint
  //    grew so far that the site fits one tile only at a lower zoom than before, the
  //    zooms new to the pyramid are built whole from all four children.
  const int min_zoom = DemZoomsOf(frame, vs, &footprint, px).min;
  const int old_min = *extent ? DemZoomsOf(frame, vs, &**extent, px).min : native;
  for (int z = native - 1; z >= min_zoom && (!changed.empty() || z < old_min); --z) {
    if (auto r = UpdateParents(update, z, old_min, footprint, px, changed); !r) return r.error();
  }
  std::vector<TileRow> rows = update.TakeRows();
  for (auto& r : mesh_rows) rows.push_back(std::move(r));
  return rows;
}

}  // namespace strata::mapping
