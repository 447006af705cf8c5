/// @file localizer_steps.h
/// @brief Internal to the localizer: what LocalizeLog's steps (localizer.cpp) hand each other
/// (the navigation records in memory, the sources with their statistics, the static
/// alignment) and the forward filter as a struct: the IMU prediction, the start at the first
/// position fix, the nodes (localizer_filter.cpp) and one update per aid
/// (localizer_updates.cpp). See localizer.h for the design.
#pragma once

#include <array>
#include <cmath>
#include <cstdint>
#include <functional>
#include <map>
#include <string>
#include <vector>

#include "strata/ingest/localizer.h"
#include "strata/ingest/sound_speed.h"

#include "eskf.h"

namespace strata::proto {
class LogHeader;
}

namespace strata::ingest::localizer_detail {

using eskf::Eskf;
using eskf::Mat15;
using eskf::Mat3;
using eskf::Nominal;
using eskf::Quat;
using eskf::Vec3;

// ---------------------------------------------------------------- events

enum class Kind : uint8_t { kImu, kDvl, kUsbl, kPressure, kGnss, kSvp, kSvs };

/// One record, compact (most are IMU samples): a, b, c = rate, specific force, field.
struct Event {
  double t = 0;
  Kind kind = Kind::kImu;
  bool flag = false;  // imu: has mag; dvl: bottom lock; gnss: has heading
  int source = 0;     // index into the source table
  int aux = -1;       // index of the aid's extra fields
  Vec3 a = Vec3::Zero(), b = Vec3::Zero(), c = Vec3::Zero();
  double s1 = 0;
};

/// The rest of an aid record.
struct Aux {
  int kind2 = 0;  // usbl kind, gnss fix, profile index
  Mat3 cov = Mat3::Zero();
  Quat q = Quat::Identity();
  double s2 = 0;
};

/// The log's navigation records in memory (step 1), in time order.
struct NavRecords {
  std::vector<Event> ev;
  std::vector<Aux> aux;  // indexed by Event::aux
  std::vector<SoundSpeedProfile> profiles;
};

// ---------------------------------------------------------------- sources

struct Extrinsic {
  Vec3 t = Vec3::Zero();
  Mat3 r = Mat3::Identity();  // sensor -> body
  bool known = false;
};

/// One source's update statistics, for its SensorReport.
struct Stats {
  SensorReport rep;
  Eigen::VectorXd sq;
  double nis_sum = 0;
  std::vector<double> accepted_t;
  int consecutive_rejects = 0;
  void Add(double t, const Eigen::VectorXd& r, double nis) {
    if (sq.size() == 0) sq = Eigen::VectorXd::Zero(r.size());
    rep.dof = static_cast<int>(r.size());
    if (nis >= 0) {
      ++rep.accepted;
      sq += r.cwiseAbs2();
      nis_sum += nis;
      accepted_t.push_back(t);
      consecutive_rejects = 0;
    } else {
      ++rep.rejected;
      ++consecutive_rejects;
    }
  }
};

/// The source table: the record sources by first appearance (and the sources derived from
/// them: "<gnss>.heading", "<imu>.mag"), each with its extrinsic from the log header and,
/// once every source is known, its statistics.
struct Sources {
  explicit Sources(const proto::LogHeader& h) : header(h) {}
  /// The index of source `s`, added (with its extrinsic, if the header has one) when new.
  int Index(const std::string& s);

  const proto::LogHeader& header;
  std::vector<std::string> names;
  std::vector<Extrinsic> extr;  // parallel to names
  std::map<std::string, int> index;
  std::map<int, int> heading;  // gnss source -> its dual-antenna heading source
  std::map<int, int> mag;      // imu source -> its magnetometer heading source
  std::vector<Stats> stats;    // parallel to names
};

// ---------------------------------------------------------------- alignment

/// Static alignment (step 3): the initial attitude, and what the filter keeps of it.
struct Alignment {
  Mat3 R_body_imu = Mat3::Identity();  // the (first) IMU's mounting
  double t_imu0 = 0, t_align_end = 0;  // the first IMU sample, the end of the still window
  Vec3 f_mean = Vec3::Zero();          // mean specific force in the window (body)
  int nf = 0;                          // its IMU samples
  double roll = 0, pitch = 0, heading = 0, heading_sigma = M_PI;
};

/// Step 2: the magnetometer's hard-iron offset into rep.hard_iron_ut (offline: from every
/// sample of the run, through the IMU mounting). Returns whether the log has GNSS heading
/// (the magnetometer heading then only fills its gaps).
bool FitMagnetometer(const std::vector<Event>& ev, const Mat3& R_body_imu, LocalizerReport& rep);

/// Step 3: static alignment over the first align_s of IMU data from t_imu0: roll and pitch
/// from the mean specific force; heading from the window's first GNSS heading, else the
/// tilt-compensated magnetometer (hard iron off, declination on), else none (sigma pi).
/// The initial attitude and the heading's source go to the report.
Alignment AlignStatic(const std::vector<Event>& ev, const Mat3& R_body_imu, double t_imu0,
                      const LocalizerOptions& o, LocalizerReport& rep);

// ---------------------------------------------------------------- forward filter

/// A smoother node: the state and covariance at time t.
struct Node {
  double t = 0;
  Nominal x;  // filtered, then smoothed
  Mat15 P;
};
/// What the smoother needs of a node besides the filtered state: the prediction into it
/// and the transition from the previous node.
struct Prediction {
  Nominal x_pred;
  Mat15 P_pred, phi;
};

/// Step 4, the forward filter over the events: the IMU samples predict, the first usable
/// position fix starts it, every aid then updates it through its gate; a node (kept for the
/// smoother) at every update time and at least every node_interval_s. The members are the
/// filter's state between events; Run is the event loop, the rest its parts, one per kind of
/// event (the updates are in localizer_updates.cpp).
struct ForwardPass {
  /// The filter at the alignment (IMU noise from the options, attitude and accelerometer
  /// bias from `al`), the gate thresholds of every source, the node storage reserved.
  /// `result` gets the report's counters and the raw fixes.
  ForwardPass(const LocalizerOptions& o, const NavRecords& nav, Sources& src, const Alignment& al,
              bool gnss_heading, double water_level_m, LocalizationResult& result);

  /// Every event in time order; `progress` gets 0.7 .. 0.95 of the whole.
  void Run(const std::function<void(double)>& progress);
  /// After the last event (when started): the span's end, a last node if the state moved
  /// since the one before, the final bias estimates.
  void Finish();

  // --- the prediction, the nodes, the start (localizer_filter.cpp)
  /// An IMU sample: propagates to it (once started), with a node every node_interval_s, the
  /// zero-velocity updates of the alignment window and the decimated magnetometer heading;
  /// its rate and specific force are held for the aids' times.
  void Predict(const Event& e);
  /// Brings the filter to time t with the last IMU sample held.
  void AdvanceTo(double t);
  /// A node at the current time, unless the state is that of the last node.
  void NewNode();
  /// An accepted update at the last node's time: the node takes the updated state.
  void AfterUpdate();
  /// An event before the filter started: a usable position fix (GNSS, or USBL other than
  /// inverted) at or after the first IMU sample starts it there, raw (no sound speed
  /// compensation); anything else is counted unusable.
  void Start(const Event& e, const Aux& ax, const Extrinsic& x, Stats& st);
  /// Starts the filter at time t from a position fix of the point at `lever_body`.
  void StartAt(const Vec3& p_fix_ned, const Mat3& cov, const Vec3& lever_body, double t);

  // --- the updates (localizer_updates.cpp)
  /// A gated update at the current time: node, update, stats.
  template <class Res, class Jac, class Cov>
  void Apply(Res r, Jac H, Cov R, int source, double t);
  /// A sound speed profile or a sound speed at the transducer: held for the acoustic aids.
  void UpdateSoundSpeed(const Event& e, const Aux& ax);
  /// An aid's record once the filter runs: advances to it, then its update.
  void Update(const Event& e, const Aux& ax, const Extrinsic& x, Stats& st);
  /// Zero velocity while the vehicle holds still for the alignment (every 0.1 s).
  void UpdateZeroVelocity(const Event& e);
  /// Magnetometer heading of an IMU sample (tilt by the filter's attitude, hard iron off,
  /// declination on), reported as the source "<imu>.mag".
  void UpdateMagHeading(const Event& e);
  /// USBL fix, range-scaled for the sound speed profile: the vehicle's position from the
  /// reference transceiver, or (inverted USBL) the fixed beacon's from the vehicle's own
  /// transceiver. Also kept as a raw fix.
  void UpdateUsbl(const Event& e, const Aux& ax, const Extrinsic& x, Stats& st, const Mat3& Rnb);
  /// The range scale of a USBL fix for the sound speed profile along its path.
  double UsblRangeScale(const Event& e) const;
  /// GNSS position (also kept as a raw fix), then its dual-antenna heading if it has one.
  void UpdateGnss(const Event& e, const Aux& ax, const Extrinsic& x, Stats& st, const Mat3& Rnb);
  /// GNSS dual-antenna heading, reported as the source "<gnss>.heading".
  void UpdateGnssHeading(const Event& e, const Aux& ax);
  /// DVL bottom-track velocity in the DVL frame, scaled by the sound speed at the
  /// transducer; without bottom lock the record is unusable.
  void UpdateDvl(const Event& e, const Aux& ax, const Extrinsic& x, Stats& st, const Mat3& Rnb);
  /// Pressure: the sensor's hydrostatic depth, as NED z below the water level.
  void UpdatePressure(const Event& e, const Extrinsic& x, Stats& st, const Mat3& Rnb);
  /// A raw fix as a body-origin position (the lever arm through the current attitude).
  void AddFix(double t, const Vec3& p_ned, const Mat3& cov_ned);

  // Inputs.
  const LocalizerOptions& o;
  const NavRecords& nav;
  Sources& src;
  const Alignment& al;
  const bool gnss_heading;     // the log has GNSS heading: the magnetometer only fills its gaps
  const double water_level_m;  // the water surface is at NED z = -water_level_m
  const double g;              // gravity, m/s^2
  const double pressure_sigma_pa;
  LocalizerReport& rep;
  std::vector<PoseWithCov>& fixes;
  // The filter, its gates, its nodes.
  Eskf f;
  // Gate thresholds per source and measurement dimension: the chi-square quantile.
  const std::vector<std::array<double, 4>> gate;
  std::vector<Node> nodes;
  std::vector<Prediction> predictions;  // parallel to nodes when smoothing
  // Between events.
  bool started = false;
  double t_cur = 0, t_node = 0;
  Vec3 w_last = Vec3::Zero(), f_last = Vec3::Zero();
  double imu_dt_nominal = 0;
  double c_svs = 0;  // latest sound speed at the transducer
  int profile = -1;
  double mag_next_t = -INFINITY;
  double last_gnss_heading_t = -INFINITY;  // magnetometer heading only without it
  double zupt_next_t = -INFINITY;
};

}  // namespace strata::ingest::localizer_detail
