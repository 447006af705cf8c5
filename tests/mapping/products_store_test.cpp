// Product tile rows: written incrementally with each version, equal to a full rebuild,
// covered by the hash chain.
#include <gtest/gtest.h>
#include <sqlite3.h>
#include <unistd.h>

#include <cmath>
#include <cstring>
#include <filesystem>

#include "strata/mapping/products.h"
#include "strata/mapping/signing.h"
#include "strata/mapping/verify.h"

namespace strata::mapping {
namespace {

namespace fs = std::filesystem;

/// A rough floor under a sonar at `o`: a square patch of points `half` m around it.
std::vector<Eigen::Vector3f> Patch(const Eigen::Vector3d& o, double floor_z, double half) {
  std::vector<Eigen::Vector3f> pts;
  for (double x = -half; x <= half; x += 0.05) {
    for (double y = -half; y <= half; y += 0.05)
      pts.emplace_back(o.x() + x, o.y() + y, floor_z + 0.2 * std::sin(0.7 * (o.x() + x)));
  }
  return pts;
}

class ProductsStoreTest : public ::testing::Test {
 protected:
  void SetUp() override {
    dir_ = fs::temp_directory_path() /
           ("strata-products-" + std::to_string(getpid()) + "-" +
            ::testing::UnitTest::GetInstance()->current_test_info()->name());
    fs::remove_all(dir_);
    site_.name = "test";
    site_.origin_lat_deg = 40.7;
    site_.origin_lon_deg = -8.1;
  }
  void TearDown() override { fs::remove_all(dir_); }

  /// Integrates a patch at x = `x_m` into `volume` and commits it with its product rows.
  VersionRecord CommitPatch(Store& store, TsdfVolume& volume, double x_m, double floor_z) {
    const Eigen::Vector3d o(x_m, 0, 4);
    const auto pts = Patch(o, floor_z, 4.0);
    volume.IntegrateRays({{o, &pts, 1.0f}});
    volume.IntegrateRays({{o, &pts, 1.0f}});  // twice: weight 2, above the DEM's threshold
    const ChangeSet changes = volume.TakeChanges();
    auto rows = UpdateProducts(volume, changes, frame_, store);
    EXPECT_TRUE(rows.ok()) << rows.error().message;
    VersionRecord v;
    v.log_sha256 = std::string(64, 'a');
    auto c = store.Commit(v, volume, changes, *rows);
    EXPECT_TRUE(c.ok()) << c.error().message;
    return *c;
  }

  fs::path dir_;
  SiteSettings site_;
  SiteFrame frame_{{40.7, -8.1, 0}};
};

TEST_F(ProductsStoreTest, IncrementalRowsEqualAFullRebuildAtEveryVersion) {
  auto store = CreateSqliteStore(dir_.string(), site_);
  ASSERT_TRUE(store.ok()) << store.error().message;
  TsdfVolume volume(site_.tsdf);
  // Three patches along x, then the first one dug 1 m deeper.
  const double xs[] = {0, 20, 40, 0};
  const double zs[] = {-1, -1, -1, -2};
  for (int i = 0; i < 4; ++i) {
    const VersionRecord v = CommitPatch(**store, volume, xs[i], zs[i]);
    const openvdb::CoordBBox b = volume.sdf()->evalActiveVoxelBoundingBox();
    const double vs = site_.tsdf.voxel_m;
    const SiteTiling tiling =
        MakeSiteTiling(frame_, (b.min().x() - 0.5) * vs, (b.min().y() - 0.5) * vs,
                       (b.max().x() + 0.5) * vs, (b.max().y() + 0.5) * vs, vs);
    const auto full = BuildDemPyramid(volume, frame_, tiling);
    ASSERT_FALSE(full.empty());
    int compared = 0;
    for (const auto& [id, tile] : full) {
      auto row = (*store)->Tile("dem", id, v.id);
      ASSERT_TRUE(row.ok());
      ASSERT_TRUE(row->has_value()) << "version " << v.id << ": no row for " << id.ToString();
      const std::string want = PackDemTile(tile);
      EXPECT_TRUE((*row)->data == want)
          << "version " << v.id << ": tile " << id.ToString() << " differs from a full build";
      ++compared;
    }
    EXPECT_GT(compared, 4);
    // A version rewrites only what it touched: the 20 m patch leaves the first one's
    // native tiles alone.
    if (i == 1) {
      auto rows = (*store)->TilesOfVersion(v.id, false);
      ASSERT_TRUE(rows.ok());
      for (const auto& r : *rows) {
        if (r.row.id.z != tiling.native_zoom) continue;
        const MercatorRect t = TileBounds(r.row.id);
        double lon = 0, lat = 0;
        MercatorToLonLat(t.x1, t.y0, lon, lat);
        EXPECT_GT(frame_.ToEnu({lat, lon, 0}).x(), 20 - 4 - 1) << r.row.id.ToString();
      }
    }
  }
  // The dig shows in the version-pinned rows: version 1's tile at the origin is above
  // version 4's (by less than the 1 m dug: one survey of weight 2 over a floor of weight 2
  // has not fully replaced it, the TSDF's business, tested in tsdf_sim_test).
  const SiteTiling t0 = MakeSiteTiling(frame_, -1, -1, 1, 1, site_.tsdf.voxel_m);
  double mx = 0, my = 0;
  LonLatToMercator(site_.origin_lon_deg, site_.origin_lat_deg, mx, my);
  const TileId at_origin = TileAt(mx, my, t0.native_zoom);
  auto before = (*store)->Tile("dem", at_origin, 1), after = (*store)->Tile("dem", at_origin, 4);
  ASSERT_TRUE(before.ok() && before->has_value() && after.ok() && after->has_value());
  const DemTile a = *DemTileOf(**before), b = *DemTileOf(**after);
  double sum = 0;
  int n = 0;
  for (size_t k = 0; k < a.z_m.size(); ++k) {
    if (std::isnan(a.z_m[k]) || std::isnan(b.z_m[k])) continue;
    sum += a.z_m[k] - b.z_m[k];
    ++n;
  }
  ASSERT_GT(n, 1000);
  EXPECT_GT(sum / n, 0.5);

  auto key = SiteKey::FromPem((*store)->public_key_pem());
  ASSERT_TRUE(key.ok());
  const VerifyReport r = VerifyStore(**store, *key);
  EXPECT_TRUE(r.ok) << r.problem;
}

TEST_F(ProductsStoreTest, AStoredTileOfAnotherSizeIsAnErrorNotACrash) {
  auto store = CreateSqliteStore(dir_.string(), site_);
  ASSERT_TRUE(store.ok()) << store.error().message;
  TsdfVolume volume(site_.tsdf);
  const Eigen::Vector3d o(0, 0, 4);
  const auto pts = Patch(o, -1, 4.0);
  volume.IntegrateRays({{o, &pts, 1.0f}});
  volume.IntegrateRays({{o, &pts, 1.0f}});
  const ChangeSet changes = volume.TakeChanges();
  auto rows = UpdateProducts(volume, changes, frame_, **store);
  ASSERT_TRUE(rows.ok()) << rows.error().message;
  // Version 1's native tile at the origin replaced by a 64 px one (a damaged row, or a
  // store written with another tile size).
  double mx = 0, my = 0;
  LonLatToMercator(site_.origin_lon_deg, site_.origin_lat_deg, mx, my);
  const TileId at_origin = TileAt(mx, my, NativeZoom(site_.origin_lat_deg, site_.tsdf.voxel_m));
  DemTile small = DemTile::Empty(at_origin, 64);
  small.z_m[0] = -1, small.count[0] = 2, small.sigma_m[0] = 0.03f;
  bool replaced = false;
  for (auto& r : *rows) {
    if (r.layer != "dem" || !(r.id == at_origin)) continue;
    r.data = PackDemTile(small);
    r.hash = Sha256(r.data.data(), r.data.size());
    replaced = true;
  }
  ASSERT_TRUE(replaced);
  VersionRecord v;
  v.log_sha256 = std::string(64, 'a');
  ASSERT_TRUE((*store)->Commit(v, volume, changes, *rows).ok());
  // The next version over the same ground: an error naming the tile, no exception.
  volume.IntegrateRays({{o, &pts, 1.0f}});
  const ChangeSet again = volume.TakeChanges();
  auto next = UpdateProducts(volume, again, frame_, **store);
  ASSERT_FALSE(next.ok());
  EXPECT_EQ(next.error().code, ErrorCode::kCorrupt);
  EXPECT_NE(next.error().message.find(at_origin.ToString()), std::string::npos)
      << next.error().message;
}

TEST_F(ProductsStoreTest, ATamperedTileRowFailsVerification) {
  {
    auto store = CreateSqliteStore(dir_.string(), site_);
    ASSERT_TRUE(store.ok());
    TsdfVolume volume(site_.tsdf);
    CommitPatch(**store, volume, 0, -1);
    CommitPatch(**store, volume, 20, -1);
  }
  sqlite3* db = nullptr;
  ASSERT_EQ(sqlite3_open((dir_ / "store.sqlite").c_str(), &db), SQLITE_OK);
  ASSERT_EQ(sqlite3_exec(db,
                         "UPDATE tiles SET data = data || x'00' WHERE rowid = (SELECT rowid FROM "
                         "tiles WHERE version = 2 LIMIT 1)",
                         nullptr, nullptr, nullptr),
            SQLITE_OK);
  sqlite3_close(db);
  auto store = OpenSqliteStore(dir_.string(), OpenMode::kRead);
  ASSERT_TRUE(store.ok());
  auto key = SiteKey::FromPem((*store)->public_key_pem());
  const VerifyReport r = VerifyStore(**store, *key);
  EXPECT_FALSE(r.ok);
  EXPECT_EQ(r.first_bad, 2);
  EXPECT_NE(r.problem.find("does not match its hash"), std::string::npos) << r.problem;
}

/// Bit for bit, NaN where the other is NaN.
bool SameBits(const std::vector<float>& a, const std::vector<float>& b) {
  return a.size() == b.size() && std::memcmp(a.data(), b.data(), a.size() * 4) == 0;
}

/// A tile as the pyramid makes them: a sloping, rough floor over part of it, the rest
/// unobserved.
DemTile Floor(int n) {
  DemTile t = DemTile::Empty({21, 5, 7}, n);
  for (int r = 0; r < n; ++r) {
    for (int c = 0; c < n; ++c) {
      if (c + r < n / 3) continue;  // an unobserved corner
      const size_t k = static_cast<size_t>(r) * n + c;
      t.z_m[k] = static_cast<float>(-112.5 + 0.03 * c - 0.01 * r + 0.004 * std::sin(1.3 * k));
      t.count[k] = static_cast<float>(1 + (k % 7) * 0.37);
      t.sigma_m[k] = static_cast<float>(0.05 / std::sqrt(t.count[k]));
    }
  }
  return t;
}

TEST(DemTilePack, AQuantizedTileRoundTripsBitForBit) {
  const DemTile t = Floor(256);
  DemTile q = t;
  QuantizeDemTile(q);
  for (size_t k = 0; k < t.z_m.size(); ++k) {
    if (std::isnan(t.z_m[k])) continue;
    ASSERT_NEAR(q.z_m[k], t.z_m[k], 0.0005 + 1e-5) << k;  // 1 mm steps, float rounding
    ASSERT_NEAR(q.count[k], t.count[k], 1.0 / 512 + 1e-6) << k;
    ASSERT_NEAR(q.sigma_m[k], t.sigma_m[k], 0.000005 + 1e-9) << k;
  }
  const std::string packed = PackDemTile(t);
  EXPECT_EQ(packed.substr(0, 4), "SDT2");
  EXPECT_EQ(PackDemTile(q), packed);  // packing rounds as QuantizeDemTile does
  // Less than half the float grids even with 4 mm of noise from cell to cell and counts
  // that jump (real terrain packs to a third: BENCHMARKS.md).
  EXPECT_LT(packed.size(), t.z_m.size() * 12 / 2) << packed.size();
  auto back = UnpackDemTile(t.id, packed);
  ASSERT_TRUE(back.ok()) << back.error().message;
  EXPECT_TRUE(SameBits(back->z_m, q.z_m));
  EXPECT_TRUE(SameBits(back->count, q.count));
  EXPECT_TRUE(SameBits(back->sigma_m, q.sigma_m));
  EXPECT_EQ(PackDemTile(*back), packed);
  DemTile again = *back;
  QuantizeDemTile(again);  // idempotent
  EXPECT_TRUE(SameBits(again.z_m, q.z_m));
}

TEST(DemTilePack, ATileOutsideTheQuantizedFormIsKeptExactly) {
  DemTile t = DemTile::Empty({21, 5, 7}, 64);
  for (size_t k = 0; k < t.z_m.size(); k += 3) {
    t.z_m[k] = -12.5f + 0.001f * k;
    t.count[k] = 3;
    t.sigma_m[k] = 0.02f;
  }
  t.count[1] = 2;  // a count where nothing is observed: not SDT2's form
  const std::string packed = PackDemTile(t);
  EXPECT_EQ(packed.substr(0, 4), "SDT1");
  auto back = UnpackDemTile(t.id, packed);
  ASSERT_TRUE(back.ok()) << back.error().message;
  EXPECT_TRUE(SameBits(back->z_m, t.z_m));
  EXPECT_TRUE(SameBits(back->count, t.count));
  EXPECT_TRUE(SameBits(back->sigma_m, t.sigma_m));
  EXPECT_EQ(PackDemTile(*back), packed);
  // An infinite height does not fit either.
  t.count[1] = 0;
  t.z_m[0] = INFINITY;
  EXPECT_EQ(PackDemTile(t).substr(0, 4), "SDT1");
}

TEST(DemTilePack, DamagedRowsAreErrorsThatNameTheTile) {
  const DemTile t = Floor(32);
  const std::string good = PackDemTile(t);
  for (const std::string& bad :
       {std::string("junk"), good.substr(0, 20), good.substr(0, good.size() - 1), good + '\0',
        good.substr(0, 4) + std::string("\0\0\0\0", 4) + good.substr(8)}) {
    auto r = UnpackDemTile(t.id, bad);
    ASSERT_FALSE(r.ok()) << bad.size();
    EXPECT_EQ(r.error().code, ErrorCode::kCorrupt);
    EXPECT_NE(r.error().message.find(t.id.ToString()), std::string::npos) << r.error().message;
  }
  // Any byte changed: an error or a tile, never a crash; the header and the bitmap
  // change what is read, the grids only values.
  uint32_t seed = 12345;
  int errors = 0;
  for (int i = 0; i < 300; ++i) {
    std::string m = good;
    seed = seed * 1664525u + 1013904223u;
    m[seed % m.size()] ^= static_cast<char>(1 + (seed >> 24) % 255);
    auto r = UnpackDemTile(t.id, m);
    if (!r.ok()) ++errors;
  }
  EXPECT_GT(errors, 0);
}

}  // namespace
}  // namespace strata::mapping
