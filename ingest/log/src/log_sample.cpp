#include "strata/ingest/log_sample.h"

#include <cmath>
#include <string>
#include <vector>

namespace strata::ingest {
namespace {

constexpr double kStartTimeS = 1.7e9;  // 2023-11-14, UTC epoch seconds

void SetV(proto::Vector3* v, double x, double y, double z) {
  v->set_x(x);
  v->set_y(y);
  v->set_z(z);
}

void AddExtrinsic(proto::LogHeader& h, const char* sensor, double x, double y, double z) {
  auto* e = h.add_extrinsics();
  e->set_sensor(sensor);
  e->set_frame(sensor);
  SetV(e->mutable_t_body_sensor_m(), x, y, z);
  e->mutable_q_body_sensor()->set_w(1.0);
}

struct Stream {
  const char* source;
  double rate_hz;
  proto::LogRecord::PayloadCase type;
};

void Fill(proto::LogRecord& r, proto::LogRecord::PayloadCase type, uint64_t i, double t) {
  const double s = std::sin(0.1 * t), c = std::cos(0.1 * t);
  switch (type) {
    case proto::LogRecord::kImu: {
      auto* m = r.mutable_imu();
      SetV(m->mutable_angular_rate_radps(), 1e-3 * s, -2e-3 * c, 0.01 * s);
      SetV(m->mutable_specific_force_mps2(), 0.05 * c, 0.02 * s, -9.80);
      SetV(m->mutable_magnetic_field_ut(), 24.0, -1.5, 38.0);
      m->set_temperature_c(21.5);
      break;
    }
    case proto::LogRecord::kDvl: {
      auto* m = r.mutable_dvl();
      SetV(m->mutable_v_dvl_mps(), 1.0 + 0.01 * s, 0.02 * c, 0.001);
      m->set_track(proto::Dvl::BOTTOM);
      m->set_valid(true);
      m->set_altitude_m(12.0 + s);
      m->set_figure_of_merit_mps(0.003);
      for (int b = 0; b < 4; ++b) {
        auto* beam = m->add_beams();
        beam->set_valid(true);
        beam->set_velocity_mps(0.3 + 0.01 * b);
        beam->set_range_m(14.0 + b);
      }
      m->set_sound_speed_mps(1490.0);
      break;
    }
    case proto::LogRecord::kUsbl: {
      auto* m = r.mutable_usbl();
      m->set_target("vehicle");
      SetV(m->mutable_p_transceiver_target_m(), 20 * c, 20 * s, 15.0);
      for (double v : {0.04, 0., 0., 0., 0.04, 0., 0., 0., 0.09}) m->mutable_cov_m2()->add_m(v);
      m->set_slant_range_m(25.0);
      m->set_travel_time_s(2 * 25.0 / 1490.0);
      m->set_sound_speed_mps(1490.0);
      break;
    }
    case proto::LogRecord::kPressure:
      r.mutable_pressure()->set_pressure_pa(101325.0 + 1025.0 * 9.80665 * (15.0 + s));
      r.mutable_pressure()->set_temperature_c(14.0);
      break;
    case proto::LogRecord::kGnss: {
      auto* m = r.mutable_gnss();
      m->mutable_position()->set_lat_deg(40.7 + 1e-6 * static_cast<double>(i % 1000));
      m->mutable_position()->set_lon_deg(-8.1);
      m->mutable_position()->set_height_m(52.0);
      m->set_fix(proto::Gnss::RTK_FIXED);
      for (double v : {4e-4, 0., 0., 0., 4e-4, 0., 0., 0., 1.6e-3})
        m->mutable_cov_enu_m2()->add_m(v);
      m->set_satellites(14);
      m->set_heading_rad(0.5 + 0.01 * s);
      m->set_heading_sigma_rad(0.0035);
      break;
    }
    case proto::LogRecord::kSoundSpeed:
      r.mutable_sound_speed()->set_speed_mps(1499.0);
      r.mutable_sound_speed()->set_depth_m(0.5);
      break;
    case proto::LogRecord::kSoundSpeedProfile: {
      auto* m = r.mutable_sound_speed_profile();
      for (double d : {0.0, 5.0, 10.0, 30.0}) {
        m->add_depth_m(d);
        m->add_speed_mps(d < 10.0 ? 1500.0 - 2.0 * d : 1480.0);
      }
      break;
    }
    case proto::LogRecord::kMultibeam: {
      auto* m = r.mutable_multibeam();
      m->set_ping_number(static_cast<uint32_t>(i));
      m->set_sound_speed_mps(1499.0);
      m->set_tx_beam_width_rad(0.0262);
      m->set_rx_beam_width_rad(0.0262);
      constexpr int kBeams = 256;
      for (int b = 0; b < kBeams; ++b) {
        const double across = (-60.0 + 120.0 * b / (kBeams - 1)) * M_PI / 180.0;
        m->add_across_angle_rad(static_cast<float>(across));
        m->add_along_angle_rad(0.0f);
        m->add_two_way_travel_time_s(static_cast<float>(2 * 20.0 / std::cos(across) / 1490.0));
        m->add_intensity_db(static_cast<float>(-20.0 - 10 * std::fabs(across)));
        m->add_quality(3);
      }
      break;
    }
    case proto::LogRecord::kRangeScan: {
      auto* m = r.mutable_range_scan();
      for (int p = 0; p < 32; ++p) {
        m->add_points_m(static_cast<float>(p * 0.1));
        m->add_points_m(1.0f);
        m->add_points_m(5.0f);
        m->add_intensity(0.5f);
      }
      break;
    }
    case proto::LogRecord::kPose: {
      auto* m = r.mutable_pose();
      SetV(m->mutable_p_map_m(), 10 * c, 10 * s, -15.0);
      m->mutable_q_map_body()->set_w(1.0);
      for (int k = 0; k < 36; ++k) m->add_cov(k % 7 == 0 ? 0.01 : 0.0);
      break;
    }
    case proto::LogRecord::kAnnotation:
      r.mutable_annotation()->set_text("line " + std::to_string(i));
      break;
    case proto::LogRecord::PAYLOAD_NOT_SET:
      break;
  }
}

}  // namespace

proto::LogHeader SampleHeader() {
  proto::LogHeader h;
  h.set_vehicle_id("sample-asv");
  h.set_vehicle_type("asv");
  h.set_start_time_s(kStartTimeS);
  auto* site = h.mutable_site();
  site->set_name("sample");
  site->mutable_origin()->set_lat_deg(40.7);
  site->mutable_origin()->set_lon_deg(-8.1);
  site->mutable_origin()->set_height_m(52.0);
  site->set_vertical_datum("origin height");
  site->set_water_level_m(0.0);
  site->set_projected_crs("EPSG:32629");
  AddExtrinsic(h, "imu", 0, 0, 0);
  AddExtrinsic(h, "dvl", 0.3, 0, 0.5);
  AddExtrinsic(h, "usbl", 0, 0, -0.5);
  AddExtrinsic(h, "pressure", -0.2, 0, 0.1);
  AddExtrinsic(h, "gnss", 0, 0, -1.5);
  AddExtrinsic(h, "mbes", 0.5, 0, 0.6);
  AddExtrinsic(h, "laser", 0.5, 0.2, 0.3);
  h.set_writer("strata log sample");
  (*h.mutable_metadata())["purpose"] = "format sample";
  return h;
}

void ForEachSampleRecord(double seconds, const std::function<void(const proto::LogRecord&)>& sink) {
  using R = proto::LogRecord;
  const std::vector<Stream> streams = {{"imu", 200, R::kImu},
                                       {"dvl", 5, R::kDvl},
                                       {"usbl", 1, R::kUsbl},
                                       {"pressure", 10, R::kPressure},
                                       {"gnss", 5, R::kGnss},
                                       {"svs", 1, R::kSoundSpeed},
                                       {"svp", 0.1, R::kSoundSpeedProfile},
                                       {"mbes", 10, R::kMultibeam},
                                       {"laser", 2, R::kRangeScan},
                                       {"ins", 1, R::kPose},
                                       {"operator", 0.1, R::kAnnotation}};
  // Merge the streams in time order (ties by stream index), as a logger writes them.
  std::vector<uint64_t> next(streams.size(), 0);
  R record;
  while (true) {
    size_t best = streams.size();
    double best_t = 0;
    for (size_t k = 0; k < streams.size(); ++k) {
      const double t = static_cast<double>(next[k]) / streams[k].rate_hz;
      if (t <= seconds && (best == streams.size() || t < best_t)) {
        best = k;
        best_t = t;
      }
    }
    if (best == streams.size()) return;
    record.Clear();
    record.set_t(kStartTimeS + best_t);
    record.set_source(streams[best].source);
    Fill(record, streams[best].type, next[best], best_t);
    sink(record);
    ++next[best];
  }
}

}  // namespace strata::ingest
