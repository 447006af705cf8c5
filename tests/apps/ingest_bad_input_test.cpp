// The ingest rows of the bad input campaign (tests/BAD_INPUTS.md): the small survey's log
// with one kind of damage at a time, through `strata ingest` (or ScanPreparer, or
// `strata simulate --terrain`), against the same log undamaged.
#include <gdal_priv.h>
#include <gtest/gtest.h>
#include <ogr_spatialref.h>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <limits>
#include <nlohmann/json.hpp>
#include <string>
#include <vector>

#include "log_edit.h"
#include "store_check.h"
#include "strata/ingest/log_reader.h"
#include "strata/ingest/log_writer.h"
#include "strata/ingest/scan_prep.h"

namespace {

namespace fs = std::filesystem;
namespace proto = strata::proto;
using namespace strata::testing;
using strata::ingest::LogReader;
using strata::ingest::LogWriter;

constexpr float kNan = std::numeric_limits<float>::quiet_NaN();
constexpr float kInf = std::numeric_limits<float>::infinity();

/// The counts `strata ingest` prints.
struct Counts {
  unsigned long long scans = 0, beams = 0, kept = 0, no_detection = 0, bad = 0, range = 0,
                     angle = 0, quality = 0, no_pose = 0;
};
Counts Parse(const std::string& out) {
  Counts c;
  const auto at = out.find(" scans, ");
  EXPECT_NE(at, std::string::npos) << out;
  if (at == std::string::npos) return c;
  const auto line = out.rfind('\n', at);
  const int n = std::sscanf(out.c_str() + (line == std::string::npos ? 0 : line + 1),
                            "%llu scans, %llu beams: %llu kept; dropped %llu no detection, %llu "
                            "bad values, %llu range gate, %llu angle gate, %llu quality gate, "
                            "%llu without a pose",
                            &c.scans, &c.beams, &c.kept, &c.no_detection, &c.bad, &c.range,
                            &c.angle, &c.quality, &c.no_pose);
  EXPECT_EQ(n, 9) << out;
  return c;
}

class IngestBadInput : public PerTestDir {
 protected:
  /// `strata ingest LOG --store STORE --poses TRUTH EXTRA`.
  static strata::testing::Run Ingest(const std::string& log, const std::string& store,
                                     const std::string& extra = "") {
    return Strata("ingest " + log + " --store " + store + " --poses " + SmallPoses() + " " + extra);
  }
  /// The undamaged log ingested (one version), and what ingest printed.
  static const std::pair<std::string, Counts>& Clean() {
    static const auto clean = [] {
      const fs::path d = SmallOneVersion();
      return std::make_pair((d / "store").string(), Parse(Slurp(d / "out.txt")));
    }();
    return clean;
  }
  /// Every active voxel of the latest grid has a finite distance and weight.
  static bool AllFinite(const std::string& store) {
    auto s = strata::mapping::OpenSqliteStore(store, strata::mapping::OpenMode::kRead);
    if (!s.ok()) return false;
    strata::mapping::TsdfVolume v((*s)->site().tsdf);
    if (!(*s)->Reconstruct(*(*s)->LatestId(), v).ok()) return false;
    uint64_t active[8];
    std::vector<float> sdf(512), w(512);
    for (const auto& o : v.AllLeaves()) {
      v.GetLeaf(o, active, sdf.data(), w.data());
      for (int i = 0; i < 512; ++i)
        if ((active[i / 64] >> (i % 64) & 1) && !(std::isfinite(sdf[i]) && std::isfinite(w[i])))
          return false;
    }
    return true;
  }
};

TEST_F(IngestBadInput, NanInfNegativeAndZeroRangesAreDroppedAndCounted) {
  proto::LogHeader h;
  auto* e = h.add_extrinsics();
  e->set_sensor("mbes");
  e->mutable_q_body_sensor()->set_w(1);
  strata::ingest::ScanPreparer prep(h);
  const strata::ingest::Pose pose{Eigen::Vector3d(1, 2, -3), Eigen::Quaterniond::Identity()};
  // Processed ranges, then two-way travel times (1500 m/s): one good beam of 10 m each.
  proto::LogRecord r;
  r.set_t(1);
  r.set_source("mbes");
  for (float x : {kNan, kInf, -kInf, -2.0f, 0.0f, 10.0f}) {
    r.mutable_multibeam()->add_across_angle_rad(0);
    r.mutable_multibeam()->add_range_m(x);
  }
  auto s = prep.Prepare(r, pose);
  ASSERT_EQ(s.points_map.size(), 1u);
  EXPECT_NEAR(s.range_m[0], 10.0, 1e-5);
  EXPECT_NEAR((s.points_map[0].cast<double>() - pose.p_map).norm(), 10.0, 1e-5);
  EXPECT_EQ(prep.stats().beams, 6u);
  EXPECT_EQ(prep.stats().bad_value, 4u);
  EXPECT_EQ(prep.stats().no_detection, 1u);
  r.mutable_multibeam()->Clear();
  r.mutable_multibeam()->set_sound_speed_mps(1500);
  for (float x : {kNan, kInf, -0.01f, 0.0f, 20.0f / 1500}) {
    r.mutable_multibeam()->add_across_angle_rad(0);
    r.mutable_multibeam()->add_two_way_travel_time_s(x);
  }
  s = prep.Prepare(r, pose);
  ASSERT_EQ(s.points_map.size(), 1u);
  EXPECT_NEAR(s.range_m[0], 10.0, 1e-3);
  EXPECT_EQ(prep.stats().bad_value, 4u + 3u);
  EXPECT_EQ(prep.stats().no_detection, 1u + 1u);
  EXPECT_EQ(prep.stats().kept, 2u);
}

TEST_F(IngestBadInput, NanInfAndNegativeTravelTimesInALogNeverReachTheGrid) {
  Log log = ReadLog(SmallLog());
  // Every 10th ping: four of its good beams broken (NaN, inf, negative time, NaN angle).
  uint64_t broken = 0;
  const auto pings = Pings(log);
  for (size_t k = 0; k < pings.size(); k += 10) {
    auto* p = log.records[pings[k]].mutable_multibeam();
    int done = 0;
    for (int b = p->across_angle_rad_size() / 2; b < p->across_angle_rad_size() && done < 4; ++b) {
      const bool good = p->two_way_travel_time_s_size() == p->across_angle_rad_size() &&
                        (p->quality_size() == 0 || p->quality(b) > 0) &&
                        std::fabs(p->across_angle_rad(b)) < 1.0 &&
                        p->two_way_travel_time_s(b) > 0.002 && p->two_way_travel_time_s(b) < 0.1;
      if (!good) continue;
      if (done < 3) p->set_two_way_travel_time_s(b, std::array{kNan, kInf, -0.01f}[done]);
      if (done == 3) p->set_across_angle_rad(b, kNan);
      ++done, ++broken;
    }
  }
  ASSERT_GT(broken, 100u);
  WriteLog(Path("nan.slog"), log.header, log.records);
  const auto r = Ingest(Path("nan.slog"), Path("store"));
  ASSERT_EQ(r.exit_code, 0) << r.out;
  const Counts c = Parse(r.out), clean = Clean().second;
  EXPECT_EQ(c.beams, clean.beams);
  EXPECT_EQ(c.bad, clean.bad + broken);
  EXPECT_EQ(c.kept, clean.kept - broken);
  EXPECT_TRUE(AllFinite(Path("store")));
  EXPECT_EQ(Strata("verify --store " + Path("store")).exit_code, 0);
}

TEST_F(IngestBadInput, TimestampsGoingBackwardsOrYearsAheadAreHandled) {
  Log log = ReadLog(SmallLog());
  const auto pings = Pings(log);
  const double t_first = log.records[pings.front()].t(), t_last = log.records[pings.back()].t();
  // A ping 5 s in the past (out of order: placed by its own time) and one 3 years ahead
  // (no pose then: dropped and counted, and no version's data time runs to it).
  log.records[pings[pings.size() / 2]].set_t(log.records[pings[pings.size() / 2]].t() - 5);
  log.records[pings[pings.size() / 3]].set_t(t_first + 3 * 365.25 * 86400);
  const auto big_beams = log.records[pings[pings.size() / 3]].multibeam().across_angle_rad_size();
  WriteLog(Path("time.slog"), log.header, log.records);
  const auto r = Ingest(Path("time.slog"), Path("store"), "--version-every 2");
  ASSERT_EQ(r.exit_code, 0) << r.out;
  const Counts c = Parse(r.out), clean = Clean().second;
  EXPECT_EQ(c.scans + 1, clean.scans);
  EXPECT_EQ(c.no_pose, clean.no_pose + 1);
  EXPECT_LT(c.kept, clean.kept);
  EXPECT_GE(c.kept + big_beams, clean.kept);
  const auto versions = StoreVersions(Path("store"));
  ASSERT_GE(versions.size(), 15u);
  for (const auto& v : versions) {
    EXPECT_GE(v.data_t0_s, t_first - 5) << v.id;
    EXPECT_LE(v.data_t1_s, t_last) << v.id;
  }
  EXPECT_TRUE(AllFinite(Path("store")));
}

TEST_F(IngestBadInput, PingsWithZeroAndAHundredThousandBeams) {
  Log log = ReadLog(SmallLog());
  const size_t at = Pings(log)[Pings(log).size() / 2];
  proto::LogRecord empty = log.records[at], huge = log.records[at];
  empty.set_t(empty.t() + 0.001);
  empty.mutable_multibeam()->clear_across_angle_rad();
  empty.mutable_multibeam()->clear_along_angle_rad();
  empty.mutable_multibeam()->clear_two_way_travel_time_s();
  empty.mutable_multibeam()->clear_quality();
  empty.mutable_multibeam()->clear_intensity_db();
  huge.set_t(huge.t() + 0.002);
  const auto& p = log.records[at].multibeam();
  auto* q = huge.mutable_multibeam();
  q->clear_across_angle_rad(), q->clear_along_angle_rad(), q->clear_two_way_travel_time_s();
  q->clear_quality(), q->clear_intensity_db();
  const int n = p.across_angle_rad_size();
  for (int i = 0; i < 100000; ++i) {
    q->add_across_angle_rad(p.across_angle_rad(i % n));
    if (p.along_angle_rad_size() == n) q->add_along_angle_rad(p.along_angle_rad(i % n));
    q->add_two_way_travel_time_s(p.two_way_travel_time_s(i % n));
    if (p.quality_size() == n) q->add_quality(p.quality(i % n));
  }
  log.records.insert(log.records.begin() + static_cast<std::ptrdiff_t>(at) + 1, {empty, huge});
  WriteLog(Path("beams.slog"), log.header, log.records);
  const auto r = Ingest(Path("beams.slog"), Path("store"));
  ASSERT_EQ(r.exit_code, 0) << r.out;
  const Counts c = Parse(r.out), clean = Clean().second;
  EXPECT_EQ(c.scans, clean.scans + 2);
  EXPECT_EQ(c.beams, clean.beams + 100000);
  EXPECT_GT(c.kept, clean.kept + 50000);  // the big ping's beams are the good ping's, repeated
  EXPECT_TRUE(AllFinite(Path("store")));
}

TEST_F(IngestBadInput, DuplicatedRecordsAreIntegratedOnce) {
  Log log = ReadLog(SmallLog());
  std::vector<proto::LogRecord> twice;
  for (const auto& rec : log.records) twice.push_back(rec), twice.push_back(rec);
  WriteLog(Path("twice.slog"), log.header, twice);
  const auto r = Ingest(Path("twice.slog"), Path("store"), "--version-every 2");
  ASSERT_EQ(r.exit_code, 0) << r.out;
  EXPECT_NE(r.out.find(std::to_string(Pings(log).size()) + " duplicated scan record(s)"),
            std::string::npos)
      << r.out;
  // The same versions, bit for bit, as the log without its duplicates.
  Reference ref(SmallReference());
  const auto got = StoreVersions(Path("store"));
  ASSERT_EQ(got.size(), ref.versions().size());
  for (size_t i = 0; i < got.size(); ++i) {
    EXPECT_EQ(strata::mapping::ToHex(got[i].delta_hash),
              strata::mapping::ToHex(ref.versions()[i].delta_hash));
    EXPECT_EQ(got[i].pings, ref.versions()[i].pings);
  }
  EXPECT_TRUE(GridAt(Path("store"), got.back().id) == ref.Grid(got.back().id));
}

TEST_F(IngestBadInput, ScansWithoutAPoseAfterTheLastVersionStillCompleteTheLog) {
  // The trajectory ends 5 s before the log does: the scans after it have no pose. The
  // log's last version (the last one with scans) is marked complete, so that ingesting
  // the log again finds it done instead of resuming into nothing.
  const Log log = ReadLog(SmallLog());
  const double t_end = log.records[Pings(log).back()].t();
  const double cut = t_end - 5.0;
  WriteTumUntil(SmallPoses(), Path("cut.tum"), cut);
  const std::string cmd =
      "ingest " + SmallLog() + " --store " + Path("store") + " --poses " + Path("cut.tum");
  const auto first = Strata(cmd + " --version-every 2");
  ASSERT_EQ(first.exit_code, 0) << first.out;
  EXPECT_GT(Parse(first.out).no_pose, 0u) << first.out;
  const auto versions = StoreVersions(Path("store"));
  ASSERT_GE(versions.size(), 3u);
  EXPECT_LE(versions.back().data_t1_s, cut);
  for (size_t i = 0; i < versions.size(); ++i) {
    EXPECT_EQ(nlohmann::json::parse(versions[i].parameters).value("log_complete", false),
              i + 1 == versions.size())
        << "version " << versions[i].id;
  }
  const auto again = Strata(cmd + " --version-every 2");
  ASSERT_EQ(again.exit_code, 0) << again.out;
  EXPECT_NE(again.out.find("is already in the store"), std::string::npos) << again.out;
  EXPECT_EQ(StoreVersions(Path("store")).size(), versions.size());
}

TEST_F(IngestBadInput, TruncatedLogKeepsEveryCompleteRecord) {
  const Log log = ReadLog(SmallLog());
  const size_t cut = Pings(log)[Pings(log).size() / 2];
  const std::string bytes = Slurp(SmallLog());
  const uint64_t at = log.offsets[cut] + 10;  // inside that ping's frame
  std::ofstream(Path("cut.slog"), std::ios::binary) << bytes.substr(0, at);
  WriteLog(Path("prefix.slog"), log.header,
           {log.records.begin(), log.records.begin() + static_cast<std::ptrdiff_t>(cut)});
  const auto r = Ingest(Path("cut.slog"), Path("store-cut"));
  ASSERT_EQ(r.exit_code, 0) << r.out;
  EXPECT_NE(r.out.find("truncated tail of 10 bytes dropped"), std::string::npos) << r.out;
  const auto p = Ingest(Path("prefix.slog"), Path("store-prefix"));
  ASSERT_EQ(p.exit_code, 0) << p.out;
  EXPECT_EQ(Parse(r.out).scans, Parse(p.out).scans);
  EXPECT_GT(Parse(r.out).scans, Pings(log).size() / 3);
  EXPECT_TRUE(GridAt(Path("store-cut"), 1) == GridAt(Path("store-prefix"), 1));
}

TEST_F(IngestBadInput, CorruptRecordInTheMiddleIsNamedByItsOffset) {
  const Log log = ReadLog(SmallLog());
  const size_t bad = Pings(log)[Pings(log).size() / 2];
  std::string bytes = Slurp(SmallLog());
  bytes[log.offsets[bad] + 40] ^= 0x20;  // a payload byte: the CRC no longer matches
  std::ofstream(Path("flip.slog"), std::ios::binary) << bytes;
  const std::string offset = std::to_string(log.offsets[bad]);
  const auto r = Ingest(Path("flip.slog"), Path("store"));
  EXPECT_EQ(r.exit_code, 1) << r.out;
  EXPECT_NE(r.out.find("bad CRC at byte offset " + offset), std::string::npos) << r.out;
  EXPECT_NE(r.out.find("--skip-corrupt"), std::string::npos) << r.out;
  EXPECT_FALSE(fs::exists(Path("store") + "/store.sqlite")) << "nothing is written";
  // --skip-corrupt: every other record is kept, the skip reported; the same grid as the
  // log without that record.
  const auto s = Ingest(Path("flip.slog"), Path("store-skip"), "--skip-corrupt");
  ASSERT_EQ(s.exit_code, 0) << s.out;
  EXPECT_NE(s.out.find("corrupt bytes at byte offset " + offset), std::string::npos) << s.out;
  auto without = log.records;
  without.erase(without.begin() + static_cast<std::ptrdiff_t>(bad));
  WriteLog(Path("without.slog"), log.header, without);
  ASSERT_EQ(Ingest(Path("without.slog"), Path("store-without")).exit_code, 0);
  EXPECT_TRUE(GridAt(Path("store-skip"), 1) == GridAt(Path("store-without"), 1));
  // A record whose frame is whole but whose timestamp is NaN: the offset and the field.
  std::string nan_log = strata::ingest::EncodeLog(
      log.header, {log.records.begin(), log.records.begin() + static_cast<std::ptrdiff_t>(bad)});
  const size_t nan_at = nan_log.size();
  proto::LogRecord nan_record = log.records[bad];
  nan_record.set_t(std::nan(""));
  strata::ingest::AppendFrame(nan_record, nan_log);
  for (size_t i = bad + 1; i < log.records.size(); ++i)
    strata::ingest::AppendFrame(log.records[i], nan_log);
  std::ofstream(Path("nan-t.slog"), std::ios::binary) << nan_log;
  const auto n = Ingest(Path("nan-t.slog"), Path("store-nan"));
  EXPECT_EQ(n.exit_code, 1) << n.out;
  EXPECT_NE(n.out.find("record at byte offset " + std::to_string(nan_at) +
                       ": timestamp (field t) is not a finite number"),
            std::string::npos)
      << n.out;
  EXPECT_FALSE(fs::exists(Path("store-nan") + "/store.sqlite"));
  auto writer = LogWriter::Open(Path("w.slog"), log.header);  // which writes no such record
  ASSERT_TRUE(writer.ok());
  EXPECT_EQ((*writer)->Write(nan_record).error().code, strata::ErrorCode::kInvalidArgument);
}

TEST_F(IngestBadInput, LogOfAnotherSiteIsRefusedAndNothingIsWritten) {
  Log log = ReadLog(SmallLog());
  log.header.mutable_site()->mutable_origin()->set_lat_deg(log.header.site().origin().lat_deg() +
                                                           0.01);  // 1.1 km north
  WriteLog(Path("elsewhere.slog"), log.header, log.records);
  const std::string store = Path("store");
  CopyStore(BaseStore(), store);
  const auto before = StoreVersions(store);
  const std::string db = Slurp(fs::path(store) / "store.sqlite");
  const auto r = Ingest(Path("elsewhere.slog"), store);
  EXPECT_EQ(r.exit_code, 1) << r.out;
  EXPECT_NE(r.out.find("strata: error: log " + Path("elsewhere.slog") + " is of site"),
            std::string::npos)
      << r.out;
  EXPECT_NE(r.out.find("origin (40.71"), std::string::npos) << r.out;
  EXPECT_NE(r.out.find("the store's site"), std::string::npos) << r.out;
  EXPECT_NE(r.out.find("(store " + store + "); nothing was written"), std::string::npos) << r.out;
  ExpectStillThere(before, store, "another site");
  EXPECT_EQ(StoreVersions(store).size(), before.size());
  EXPECT_TRUE(Slurp(fs::path(store) / "store.sqlite") == db);
}

/// A 16 x 16 GeoTIFF ramp with a geotransform; with a CRS (UTM 29N) or without.
void WriteDem(const std::string& path, bool with_crs) {
  GDALAllRegister();
  auto* driver = GetGDALDriverManager()->GetDriverByName("GTiff");
  std::unique_ptr<GDALDataset> ds(driver->Create(path.c_str(), 16, 16, 1, GDT_Float32, nullptr));
  ASSERT_TRUE(ds);
  double gt[6] = {500000, 2, 0, 4500000, 0, -2};
  ds->SetGeoTransform(gt);
  if (with_crs) {
    OGRSpatialReference srs;
    srs.importFromEPSG(32629);
    ds->SetSpatialRef(&srs);
  }
  std::vector<float> z(256);
  for (int i = 0; i < 256; ++i) z[i] = static_cast<float>(i % 16 + i / 16);
  ASSERT_EQ(ds->GetRasterBand(1)->RasterIO(GF_Write, 0, 0, 16, 16, z.data(), 16, 16, GDT_Float32, 0,
                                           0, nullptr),
            CE_None);
}

TEST_F(IngestBadInput, TerrainGeoTiffWithoutACrsIsAClearError) {
  WriteDem(Path("no-crs.tif"), false);
  WriteDem(Path("utm.tif"), true);
  const auto bad = Strata("simulate --scenario small --duration 2 --terrain " + Path("no-crs.tif") +
                          " --out " + Path("sim-bad"));
  EXPECT_EQ(bad.exit_code, 1) << bad.out;
  EXPECT_NE(bad.out.find("strata: error: terrain '" + Path("no-crs.tif") +
                         "' has no coordinate reference system"),
            std::string::npos)
      << bad.out;
  EXPECT_FALSE(fs::exists(Path("sim-bad") + "/survey.slog"));
  const auto good = Strata("simulate --scenario small --duration 2 --terrain " + Path("utm.tif") +
                           " --out " + Path("sim-good"));
  EXPECT_EQ(good.exit_code, 0) << good.out;
  EXPECT_TRUE(fs::exists(Path("sim-good") + "/survey.slog"));
}

}  // namespace
