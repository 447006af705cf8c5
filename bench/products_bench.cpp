// Product costs of issue 6's targets, on a store `strata ingest` built:
//   products_bench STORE LOG POSES.tum [PARTS]
// PARTS: which of the parts below to run, e.g. "23" (default "1234"; 4 needs 1).
// 1. The full pyramid (DEM + mesh) of the store's latest version: UpdateProducts with
//    every leaf changed, against an empty store of the same site (what a first version
//    pays).
// 2. One ping: a ping of LOG (from the middle of the log) integrated into the latest
//    volume, then the rows it changes, DEM only (every zoom) and DEM + mesh.
// 3. 10 s of pings (around the same time): the same, DEM + mesh.
// 4. Mesh size: each native-zoom mesh tile's GLB against its uncompressed mesh (float32
//    positions and normals, uint32 indices).
// Each timing is the best of three runs (nothing is committed, so each run starts from the
// same store). The volume is the store's latest version, reconstructed; pings are
// integrated with the ray model, ingest's default.
#include <unistd.h>

#include <algorithm>
#include <chrono>
#include <cstdio>
#include <filesystem>
#include <functional>
#include <map>

#include "strata/ingest/pose_trajectory.h"
#include "strata/ingest/scan_loop.h"
#include "strata/mapping/products.h"
#include "strata/mapping/store.h"

namespace {

using namespace strata;
namespace fs = std::filesystem;

template <class T>
T Check(Result<T> r, const char* what) {
  if (!r) {
    std::fprintf(stderr, "products_bench: %s: %s\n", what, r.error().message.c_str());
    std::exit(1);
  }
  if constexpr (!std::is_void_v<T>) return std::move(*r);
}

/// The best wall time of `runs` calls of f, seconds.
double Best(int runs, const std::function<void()>& f) {
  double best = 1e30;
  for (int i = 0; i < runs; ++i) {
    const auto t0 = std::chrono::steady_clock::now();
    f();
    best = std::min(best,
                    std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count());
  }
  return best;
}

struct RowCount {
  size_t dem = 0, mesh = 0, dem_bytes = 0, mesh_bytes = 0;
  int min_z = 99, max_z = 0;
};
RowCount Count(const std::vector<mapping::TileRow>& rows) {
  RowCount c;
  for (const auto& r : rows) {
    (r.layer == "dem" ? c.dem : c.mesh) += 1;
    (r.layer == "dem" ? c.dem_bytes : c.mesh_bytes) += r.data.size();
    c.min_z = std::min(c.min_z, r.id.z);
    c.max_z = std::max(c.max_z, r.id.z);
  }
  return c;
}

}  // namespace

int main(int argc, char** argv) {
  if (argc != 4 && argc != 5) {
    std::fprintf(stderr, "usage: products_bench STORE LOG POSES.tum [PARTS]\n");
    return 2;
  }
  const std::string parts = argc == 5 ? argv[4] : "1234";
  const auto part = [&](char p) { return parts.find(p) != std::string::npos; };
  auto store = Check(mapping::OpenSqliteStore(argv[1], mapping::OpenMode::kRead), "store");
  const mapping::SiteSettings site = store->site();
  const mapping::SiteFrame frame({site.origin_lat_deg, site.origin_lon_deg, site.origin_h_m});
  const int64_t latest = Check(store->LatestId(), "latest");
  mapping::TsdfVolume base(site.tsdf);
  const double t_rec = Best(1, [&] { Check(store->Reconstruct(latest, base), "reconstruct"); });
  size_t leaves = 0;
  for (auto it = base.sdf()->tree().cbeginLeaf(); it; ++it) ++leaves;
  std::printf("store %s: version %lld, %zu leaves, reconstructed in %.2f s\n", argv[1],
              static_cast<long long>(latest), leaves, t_rec);

  // 1. The full pyramid against an empty store of the site.
  const fs::path tmp = fs::temp_directory_path() / ("products-bench-" + std::to_string(getpid()));
  fs::remove_all(tmp);
  auto empty = Check(mapping::CreateSqliteStore(tmp.string(), site), "empty store");
  mapping::ChangeSet all;
  for (auto it = base.sdf()->tree().cbeginLeaf(); it; ++it) {
    all.leaves.push_back(it->origin());
    all.bbox.expand(it->getNodeBoundingBox());
  }
  std::vector<mapping::TileRow> full;
  RowCount fc;
  if (part('1')) {
    const double t_full = Best(3, [&] {
      full = Check(mapping::UpdateProducts(base, all, frame, *empty), "full pyramid");
    });
    fc = Count(full);
    std::printf(
        "1. full pyramid (DEM + mesh): %.2f s; %zu DEM rows (%.1f MB), %zu mesh rows (%.1f MB), "
        "zooms %d-%d (target: under 30 s)\n",
        t_full, fc.dem, fc.dem_bytes / 1e6, fc.mesh, fc.mesh_bytes / 1e6, fc.min_z, fc.max_z);
  }

  // 2 and 3. Pings of the log around its middle, integrated into copies of the volume.
  const auto poses = Check(ingest::PoseTrajectory::ReadTum(argv[3]), "poses");
  std::vector<ingest::PreparedScan> scans;
  Check(ingest::PrepareLogScans(argv[2], poses,
                                [&](const ingest::PreparedScan& s) { scans.push_back(s); }),
        "log");
  if (scans.size() < 10) {
    std::fprintf(stderr, "products_bench: the log has %zu scans\n", scans.size());
    return 1;
  }
  const size_t mid = scans.size() / 2;
  // The latest volume reconstructed into `v`, then scans [first, last) integrated: their
  // changes.
  const auto changes_of = [&](size_t first, size_t last, mapping::TsdfVolume& v) {
    Check(store->Reconstruct(latest, v), "reconstruct");
    std::vector<mapping::ScanView> views;
    for (size_t i = first; i < last; ++i)
      views.push_back({scans[i].origin_map, &scans[i].points_map, 1.0f, 0.0});  // ray model
    v.TakeChanges();
    v.IntegrateRays(views);
    return v.TakeChanges();
  };
  mapping::ProductOptions dem_only;
  dem_only.mesh_levels = 0;
  const mapping::ProductOptions with_mesh;
  if (part('2')) {
    mapping::TsdfVolume v(site.tsdf);
    const mapping::ChangeSet one = changes_of(mid, mid + 1, v);
    std::vector<mapping::TileRow> rows;
    const double t_dem = Best(3, [&] {
      rows = Check(mapping::UpdateProducts(v, one, frame, *store, dem_only), "one ping");
    });
    const RowCount c1 = Count(rows);
    const double t_both = Best(3, [&] {
      rows = Check(mapping::UpdateProducts(v, one, frame, *store, with_mesh), "one ping");
    });
    const RowCount c2 = Count(rows);
    std::printf(
        "2. one ping (%zu points, %zu leaves changed): DEM tiles at every zoom %.1f ms (%zu "
        "rows, zooms %d-%d; target: under 50 ms); DEM + mesh %.1f ms (%zu + %zu rows)\n",
        scans[mid].points_map.size(), one.leaves.size(), t_dem * 1e3, c1.dem, c1.min_z, c1.max_z,
        t_both * 1e3, c2.dem, c2.mesh);
  }
  if (part('3')) {
    size_t last = mid;
    while (last < scans.size() && scans[last].t_s < scans[mid].t_s + 10.0) ++last;
    mapping::TsdfVolume v(site.tsdf);
    const mapping::ChangeSet ten = changes_of(mid, last, v);
    std::vector<mapping::TileRow> rows;
    const double t = Best(3, [&] {
      rows = Check(mapping::UpdateProducts(v, ten, frame, *store, with_mesh), "10 s");
    });
    const RowCount c = Count(rows);
    std::printf(
        "3. 10 s of pings (%zu pings, %zu leaves changed): DEM + mesh %.2f s (%zu DEM + %zu "
        "mesh rows; target: under 2 s)\n",
        last - mid, ten.leaves.size(), t, c.dem, c.mesh);
  }

  // 4. Mesh sizes at the native zoom.
  if (part('4') && part('1')) {
    size_t glb = 0, raw = 0, tiles = 0, triangles = 0;
    for (const auto& r : full) {
      if (r.layer != "mesh" || r.id.z != fc.max_z || r.data.empty()) continue;
      const auto m =
          Check(mapping::ExtractMeshTile(base, frame, r.id, fc.max_z, with_mesh.mesh), "mesh tile");
      raw += m.positions.size() * 12 + m.normals.size() * 12 + m.indices.size() * 4;
      glb += r.data.size();
      triangles += m.triangles();
      ++tiles;
    }
    std::printf(
        "4. mesh tiles at zoom %d: %zu tiles, %zu triangles; GLB %.2f MB against %.2f MB "
        "uncompressed: %.1fx smaller (target: at least 5x)\n",
        fc.max_z, tiles, triangles, glb / 1e6, raw / 1e6, glb ? double(raw) / glb : 0.0);
  }
  empty.reset();
  fs::remove_all(tmp);
  return 0;
}
