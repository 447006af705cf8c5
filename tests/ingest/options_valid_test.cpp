// IsValid of the ingest options structs (and strata::log's LogReaderOptions): the
// defaults pass, a bad value (a NaN where a double is checked) is refused naming its
// field, and the library's entry points refuse what IsValid refuses.
#include <gtest/gtest.h>

#include <cmath>
#include <limits>
#include <string>

#include "../options_check.h"
#include "strata/ingest/consistency.h"
#include "strata/ingest/ingest_log.h"
#include "strata/ingest/localizer.h"
#include "strata/ingest/log_reader.h"
#include "strata/ingest/map_registration.h"
#include "strata/ingest/registration.h"
#include "strata/ingest/scan_prep.h"
#include "strata/ingest/slam.h"

namespace strata::ingest {
namespace {

using ::strata::testing::ExpectValid;
using ::strata::testing::kNaN;

IngestOptions Ingest() {
  IngestOptions o;
  o.log_path = "survey.slog";
  o.store_dir = "store";
  return o;
}

TEST(OptionsValid, DefaultsAreValid) {
  ExpectValid(LogReaderOptions{});
  ExpectValid(LocalizerOptions{});
  ExpectValid(SlamOptions{});
  ExpectValid(IcpOptions{});
  ExpectValid(MapRegistrationOptions{});
  ExpectValid(ConsistencyOptions{});
  ExpectValid(ScanPrepOptions{});
  // The paths have no default: with them, the rest of the defaults (also registering).
  ExpectValid(Ingest());
  IngestOptions reg = Ingest();
  reg.register_to_map = true;
  ExpectValid(reg);
  // A refusal with no place to say why is still a refusal.
  LogReaderOptions bad;
  bad.chunk_bytes = 0;
  EXPECT_FALSE(bad.IsValid(nullptr));
}

TEST(OptionsValid, LogReaderOptions) {
  LogReaderOptions o;
  o.chunk_bytes = 0;
  EXPECT_REFUSED(o, "chunk_bytes");
  o.chunk_bytes = size_t{1} << 40;
  EXPECT_REFUSED(o, "chunk_bytes");
  // The reader refuses it before reading.
  auto r = LogReader::FromBytes("anything", o);
  ASSERT_FALSE(r.ok());
  EXPECT_EQ(r.error().code, ErrorCode::kInvalidArgument);
  EXPECT_NE(r.error().message.find("chunk_bytes"), std::string::npos) << r.error().message;
}

TEST(OptionsValid, LocalizerOptions) {
  LocalizerOptions o;
  o.node_interval_s = kNaN;
  EXPECT_REFUSED(o, "node_interval_s");
  o = {};
  o.node_interval_s = 20;
  EXPECT_REFUSED(o, "node_interval_s");
  o = {};
  o.gate_probability = 1;
  EXPECT_REFUSED(o, "gate_probability");
  o = {};
  o.gate_probability_by_source["usbl"] = 0.4;
  EXPECT_REFUSED(o, "gate_probability_by_source[usbl]");
  o = {};
  o.gravity_mps2 = -9.8;
  EXPECT_REFUSED(o, "gravity_mps2");
  o = {};
  o.align_s = INFINITY;
  EXPECT_REFUSED(o, "align_s");
  o = {};
  o.declination_deg = 400;
  EXPECT_REFUSED(o, "declination_deg");
  o = {};
  o.mag_rate_hz = 0;
  EXPECT_REFUSED(o, "mag_rate_hz");
  // Zero and NaN are "from the log" where the header says so.
  o = {};
  o.gravity_mps2 = 9.81;
  o.declination_deg = kNaN;
  o.water_density_kgpm3 = 1025;
  ExpectValid(o);
}

TEST(OptionsValid, SlamOptions) {
  SlamOptions o;
  o.node_spacing_s = 0.05;  // strata slam --node-spacing: [0.1, 600]
  EXPECT_REFUSED(o, "node_spacing_s");
  o = {};
  o.voxel_m = kNaN;
  EXPECT_REFUSED(o, "voxel_m");
  o = {};
  o.iterations = 101;
  EXPECT_REFUSED(o, "iterations");
  o = {};
  o.default_sigma.pos_m.x() = 0;
  EXPECT_REFUSED(o, "default_sigma.pos_m");
  o = {};
  o.estimate_boresight = true;
  o.boresight_sigma_rad = 1.5;
  EXPECT_REFUSED(o, "boresight_sigma_rad");
  o = {};
  o.prior_sigmas.resize(2);
  o.prior_sigmas[0].t_s = 10;
  o.prior_sigmas[1].t_s = 5;
  EXPECT_REFUSED(o, "prior_sigmas[1]");
  o = {};
  o.consistency.cell_m = 0;
  EXPECT_REFUSED(o, "consistency: cell_m");
}

TEST(OptionsValid, IcpOptions) {
  IcpOptions o;
  o.max_correspondence_m = kNaN;
  EXPECT_REFUSED(o, "max_correspondence_m");
  o = {};
  o.normal_neighbours = 2;
  EXPECT_REFUSED(o, "normal_neighbours");
  o = {};
  o.min_correspondences = 0;
  EXPECT_REFUSED(o, "min_correspondences");
  // AlignPointToPlane refuses it before looking at the points.
  auto r = AlignPointToPlane({}, {}, Eigen::Isometry3d::Identity(), o);
  ASSERT_FALSE(r.ok());
  EXPECT_EQ(r.error().code, ErrorCode::kInvalidArgument);
  EXPECT_NE(r.error().message.find("min_correspondences"), std::string::npos) << r.error().message;
}

TEST(OptionsValid, MapRegistrationOptions) {
  MapRegistrationOptions o;
  o.window_pings = 0;  // strata ingest --register-window: [1, 10000]
  EXPECT_REFUSED(o, "window_pings must be in [1, 10000]");
  o.window_pings = 10001;
  EXPECT_REFUSED(o, "window_pings");
  o = {};
  o.point_sigma_m = kNaN;
  EXPECT_REFUSED(o, "point_sigma_m");
  o = {};
  o.min_weight = -1;
  EXPECT_REFUSED(o, "min_weight");
  o = {};
  o.q_pos_m = 0;
  EXPECT_REFUSED(o, "q_pos_m");
}

TEST(OptionsValid, ConsistencyOptions) {
  ConsistencyOptions o;
  o.cell_m = 0.01;  // strata eval consistency --cell: [0.02, 100]
  EXPECT_REFUSED(o, "cell_m");
  o = {};
  o.pass_turn_deg = kNaN;
  EXPECT_REFUSED(o, "pass_turn_deg");
  o = {};
  o.min_points = 2;
  EXPECT_REFUSED(o, "min_points");
  o = {};
  o.prep.max_range_m = 0;
  EXPECT_REFUSED(o, "prep: max_range_m");
  // EvaluateConsistency refuses it before opening the log.
  auto r = EvaluateConsistency("/nonexistent.slog", PoseTrajectory(), o);
  ASSERT_FALSE(r.ok());
  EXPECT_EQ(r.error().code, ErrorCode::kInvalidArgument);
  EXPECT_NE(r.error().message.find("max_range_m"), std::string::npos) << r.error().message;
}

TEST(OptionsValid, ScanPrepOptions) {
  ScanPrepOptions o;
  o.min_range_m = kNaN;
  EXPECT_REFUSED(o, "min_range_m");
  o = {};
  o.max_range_m = o.min_range_m;
  EXPECT_REFUSED(o, "max_range_m");
  o = {};
  o.max_abs_across_deg = 0;
  EXPECT_REFUSED(o, "max_abs_across_deg");
  o = {};
  o.boresight_rad.y() = kNaN;
  EXPECT_REFUSED(o, "boresight_rad");
}

TEST(OptionsValid, IngestOptions) {
  IngestOptions o = Ingest();
  o.log_path.clear();
  EXPECT_REFUSED(o, "log_path");
  o = Ingest();
  o.store_dir.clear();
  EXPECT_REFUSED(o, "store_dir");
  o = Ingest();
  o.version_every_s = kNaN;  // strata ingest --version-every: >= 0
  EXPECT_REFUSED(o, "version_every_s");
  o = Ingest();
  o.weight = 0;  // strata ingest --weight: > 0
  EXPECT_REFUSED(o, "weight");
  o = Ingest();
  o.prep.min_echo_snr = -1;
  EXPECT_REFUSED(o, "prep: min_echo_snr");
  // The registration's settings count only when registering.
  o = Ingest();
  o.registration.window_pings = 0;
  ExpectValid(o);
  o.register_to_map = true;
  EXPECT_REFUSED(o, "registration: window_pings must be in [1, 10000]");
}

}  // namespace
}  // namespace strata::ingest
