// strata eval ape | eval rpe | calibrate
#include <cmath>
#include <cstdint>
#include <cstdio>
#include <map>
#include <memory>
#include <nlohmann/json.hpp>
#include <string>
#include <utility>
#include <vector>

#include "commands.h"
#include "strata/ingest/calibration.h"
#include "strata/ingest/evaluation.h"

namespace strata::apps {
namespace {

using json = nlohmann::ordered_json;

struct EvalOptions {
  std::string ref, est;
  ingest::TrajectoryFormat format = ingest::TrajectoryFormat::kTum;
  ingest::PoseErrorOptions config;
  bool json = false;
  double from_s = -INFINITY, to_s = INFINITY;  ///< window on the estimate's times
};

const char* Unit(ingest::PoseRelation r) {
  switch (r) {
    case ingest::PoseRelation::kTranslation:
      return "m";
    case ingest::PoseRelation::kRotationAngleDeg:
      return "deg";
    case ingest::PoseRelation::kRotationAngleRad:
      return "rad";
    default:
      return "unit-less";
  }
}

const char* Describe(ingest::PoseRelation r) {
  switch (r) {
    case ingest::PoseRelation::kTranslation:
      return "translation part";
    case ingest::PoseRelation::kRotation:
      return "rotation part";
    case ingest::PoseRelation::kRotationAngleDeg:
      return "rotation angle in degrees";
    case ingest::PoseRelation::kRotationAngleRad:
      return "rotation angle in radians";
    case ingest::PoseRelation::kFull:
      return "full transformation";
  }
  return "";
}

ingest::MatchedPoses ReadAndAssociate(const std::string& ref_path, const std::string& est_path,
                                      ingest::TrajectoryFormat format, double max_diff_s,
                                      double from_s = -INFINITY, double to_s = INFINITY) {
  const auto ref = Unwrap(ingest::ReadEvalTrajectory(ref_path, format));
  auto est = Unwrap(ingest::ReadEvalTrajectory(est_path, format));
  if (est.has_times() && (std::isfinite(from_s) || std::isfinite(to_s))) {
    ingest::EvalTrajectory w;
    for (size_t i = 0; i < est.t_s.size(); ++i) {
      if (est.t_s[i] < from_s || est.t_s[i] > to_s) continue;
      w.t_s.push_back(est.t_s[i]);
      w.T_map_body.push_back(est.T_map_body[i]);
    }
    if (w.t_s.empty()) throw DataError(est_path + ": no pose in the --from/--to window");
    est = std::move(w);
  }
  auto m = ingest::Associate(ref, est, max_diff_s);
  if (!m.ok()) throw DataError(ref_path + " vs " + est_path + ": " + m.error().message);
  return std::move(m).value();
}

void RunEval(const EvalOptions& o, bool rpe) {
  std::string why;
  if (!o.config.IsValid(&why)) throw CLI::ValidationError(why);
  const auto matched =
      ReadAndAssociate(o.ref, o.est, o.format, o.config.max_diff_s, o.from_s, o.to_s);
  const auto r =
      Unwrap(rpe ? ingest::ComputeRpe(matched, o.config) : ingest::ComputeApe(matched, o.config));
  const auto& s = r.stats;
  if (o.json) {
    json j = {{"metric", rpe ? "rpe" : "ape"},
              {"unit", Unit(o.config.relation)},
              {"matched", r.matched},
              {"n", s.n},
              {"rmse", s.rmse},
              {"mean", s.mean},
              {"median", s.median},
              {"std", s.std},
              {"min", s.min},
              {"max", s.max},
              {"sse", s.sse}};
    if (o.config.align == ingest::Alignment::kSim3) j["scale"] = r.alignment.scale;
    std::printf("%s\n", j.dump(2).c_str());
    return;
  }
  static const char* kAlign[] = {"no alignment", "SE(3) Umeyama alignment",
                                 "Sim(3) Umeyama alignment"};
  std::printf("%s w.r.t. %s (%s)", rpe ? "RPE" : "APE", Describe(o.config.relation),
              Unit(o.config.relation));
  if (rpe) {
    std::printf(" for delta = %g (%s) using %s pairs", o.config.delta,
                o.config.delta_unit == ingest::DeltaUnit::kFrames ? "frames" : "m",
                o.config.all_pairs ? "all" : "consecutive");
  }
  std::printf("\n(%s", kAlign[static_cast<int>(o.config.align)]);
  if (o.config.align == ingest::Alignment::kSim3) std::printf(", scale %.9f", r.alignment.scale);
  std::printf("; %zu matched poses, %zu %s)\n\n", r.matched, s.n, rpe ? "pairs" : "errors");
  const std::pair<const char*, double> rows[] = {
      {"max", s.max},   {"mean", s.mean}, {"median", s.median}, {"min", s.min},
      {"rmse", s.rmse}, {"sse", s.sse},   {"std", s.std}};
  for (const auto& [name, v] : rows) std::printf("%10s  %.9f\n", name, v);
}

struct CalibrateOptions {
  std::string ref, target;
  ingest::TrajectoryFormat format = ingest::TrajectoryFormat::kTum;
  double max_diff_s = 0.01;
  ingest::HandEyeOptions hand_eye;
  bool json = false;
};

json TransformJson(const Eigen::Isometry3d& T) {
  const Eigen::Matrix3d R = T.linear();
  const Eigen::Vector3d rpy_deg = ingest::RollPitchYawRad(R) * 180.0 / M_PI;
  const Eigen::Vector3d t = T.translation();
  json rows = json::array();
  for (int i = 0; i < 3; ++i) rows.push_back({R(i, 0), R(i, 1), R(i, 2)});
  return {{"R", rows},
          {"roll_pitch_yaw_deg", {rpy_deg.x(), rpy_deg.y(), rpy_deg.z()}},
          {"t_m", {t.x(), t.y(), t.z()}}};
}

void PrintTransform(const Eigen::Isometry3d& T) {
  const Eigen::Matrix3d R = T.linear();
  const Eigen::Vector3d rpy_deg = ingest::RollPitchYawRad(R) * 180.0 / M_PI;
  const Eigen::Vector3d t = T.translation();
  for (int i = 0; i < 3; ++i) std::printf("  R  [% .9f % .9f % .9f]\n", R(i, 0), R(i, 1), R(i, 2));
  std::printf("  roll %.6f  pitch %.6f  yaw %.6f deg\n", rpy_deg.x(), rpy_deg.y(), rpy_deg.z());
  std::printf("  t  [% .6f % .6f % .6f] m\n", t.x(), t.y(), t.z());
}

void RunCalibrate(const CalibrateOptions& o) {
  std::string why;
  if (!o.hand_eye.IsValid(&why)) throw CLI::ValidationError(why);
  const auto matched = ReadAndAssociate(o.ref, o.target, o.format, o.max_diff_s);
  // (b) first: the mounting X lets (a) fit the frames without the lever arm.
  const auto hand_eye = ingest::CalibrateHandEye(matched, o.hand_eye);
  const Eigen::Isometry3d X =
      hand_eye.ok() ? hand_eye->T_refbody_targetbody : Eigen::Isometry3d::Identity();
  const auto frames = Unwrap(ingest::AlignFrames(matched, X));
  if (o.json) {
    json j = {{"matched", matched.size()}};
    j["frame_alignment"] = TransformJson(frames.T_ref_target);
    j["frame_alignment"]["lever_arm_removed"] = hand_eye.ok();
    j["frame_alignment"]["rms_m"] = {{"before", frames.rms_before_m},
                                     {"after", frames.rms_after_m}};
    if (hand_eye.ok()) {
      j["hand_eye"] = TransformJson(X);
      j["hand_eye"]["pairs"] = hand_eye->pairs;
      j["hand_eye"]["rot_rms_deg"] = {{"before", hand_eye->rot_rms_before_deg},
                                      {"after", hand_eye->rot_rms_after_deg}};
      j["hand_eye"]["trans_rms_m"] = {{"before", hand_eye->trans_rms_before_m},
                                      {"after", hand_eye->trans_rms_after_m}};
    } else {
      j["hand_eye"] = {{"error", hand_eye.error().message}};
    }
    std::printf("%s\n", j.dump(2).c_str());
    return;
  }
  std::printf("%zu matched poses\n\n", matched.size());
  std::printf("frame alignment T_ref_target (x_ref = R x_target + t)%s:\n",
              hand_eye.ok() ? ", lever arm from the hand-eye X removed" : "");
  PrintTransform(frames.T_ref_target);
  std::printf("  position residual RMS: %.6f m before, %.6f m after\n\n", frames.rms_before_m,
              frames.rms_after_m);
  if (!hand_eye.ok()) {
    std::printf("%s\n", hand_eye.error().message.c_str());
    return;
  }
  std::printf("hand-eye X = T_refbody_targetbody (A X = X B, %zu motion pairs):\n",
              hand_eye->pairs);
  PrintTransform(X);
  std::printf("  rotation residual RMS: %.6f deg before, %.6f deg after\n",
              hand_eye->rot_rms_before_deg, hand_eye->rot_rms_after_deg);
  std::printf("  translation residual RMS: %.6f m before, %.6f m after\n",
              hand_eye->trans_rms_before_m, hand_eye->trans_rms_after_m);
}

// An option taking one of `choices` (keyword -> value), shown as "--name a|b|c" in --help
// with the first `shown` keywords (the rest are accepted aliases).
template <class T>
void AddKeyword(CLI::App* cmd, const std::string& name, T* value,
                const std::vector<std::pair<std::string, T>>& choices, const std::string& help,
                size_t shown = SIZE_MAX) {
  std::string keywords, fallback;
  for (size_t i = 0; i < choices.size(); ++i) {
    const auto& [key, v] = choices[i];
    if (i < shown) keywords += (keywords.empty() ? "" : "|") + key;
    if (v == *value && fallback.empty()) fallback = key;
  }
  cmd->add_option(name, *value, help + " (default " + fallback + ")")
      ->transform(CLI::CheckedTransformer(std::map<std::string, T>(choices.begin(), choices.end())))
      ->option_text(keywords);
}

const std::vector<std::pair<std::string, ingest::TrajectoryFormat>> kFormats = {
    {"tum", ingest::TrajectoryFormat::kTum}, {"kitti", ingest::TrajectoryFormat::kKitti}};
const char* kFormatHelp =
    "trajectory files: tum (t x y z qx qy qz qw per line) or kitti (3x4 [R|t] per line, no "
    "times: poses go by index)";

void AddEvalOptions(CLI::App* cmd, EvalOptions* o, const char* est_help) {
  cmd->add_option("--ref", o->ref, "reference trajectory (ground truth)")
      ->required()
      ->check(CLI::ExistingFile);
  cmd->add_option("--est", o->est, est_help)->required()->check(CLI::ExistingFile);
  AddKeyword(cmd, "--format", &o->format, kFormats, kFormatHelp);
  AddKeyword(cmd, "--align", &o->config.align,
             {{"none", ingest::Alignment::kNone},
              {"se3", ingest::Alignment::kSe3},
              {"sim3", ingest::Alignment::kSim3}},
             "Umeyama alignment of the estimate to the reference on matched positions first: "
             "rotation + translation, also scale, or none (accuracy targets use none)");
  cmd->add_option("--n-to-align", o->config.n_to_align,
                  "align on the first N matched poses (-1: all)")
      ->capture_default_str();
  AddKeyword(cmd, "--pose-relation,-r", &o->config.relation,
             {{"trans", ingest::PoseRelation::kTranslation},
              {"rot", ingest::PoseRelation::kRotation},
              {"rot_deg", ingest::PoseRelation::kRotationAngleDeg},
              {"rot_rad", ingest::PoseRelation::kRotationAngleRad},
              {"full", ingest::PoseRelation::kFull},
              {"trans_part", ingest::PoseRelation::kTranslation},
              {"rot_part", ingest::PoseRelation::kRotation},
              {"angle_deg", ingest::PoseRelation::kRotationAngleDeg},
              {"angle_rad", ingest::PoseRelation::kRotationAngleRad}},
             "what the error compares: translation (m), |R_E - I|, rotation angle (deg, rad) "
             "or |E - I| (evo's trans_part, rot_part, angle_deg, angle_rad also accepted)",
             /*shown=*/5);
  cmd->add_option("--max-diff", o->config.max_diff_s, "max time difference of associated poses, s")
      ->check(CLI::NonNegativeNumber)
      ->capture_default_str();
  cmd->add_option("--from", o->from_s, "evaluate only estimate poses at or after this time (s)");
  cmd->add_option("--to", o->to_s, "evaluate only estimate poses at or before this time (s)");
  cmd->add_flag("--json", o->json, "print the statistics as one JSON object");
}

}  // namespace

void RegisterEvalCommands(CLI::App& app) {
  auto* eval = app.add_subcommand(
      "eval",
      "Accuracy: trajectories (absolute and relative pose error, as the evo package), a "
      "survey's cross-pass consistency, DEMs against the true terrain");
  eval->require_subcommand(1);

  auto ape_o = std::make_shared<EvalOptions>();
  auto* ape = eval->add_subcommand(
      "ape",
      "Absolute pose error: each estimate pose against the reference pose nearest in time "
      "(within --max-diff), after the optional alignment; as evo_ape");
  AddEvalOptions(ape, ape_o.get(), "estimated trajectory");
  ape->callback([ape_o] { RunEval(*ape_o, /*rpe=*/false); });

  auto rpe_o = std::make_shared<EvalOptions>();
  auto* rpe = eval->add_subcommand(
      "rpe",
      "Relative pose error: error of the relative motion between pose pairs --delta apart, "
      "E = (Q_i^-1 Q_j)^-1 (P_i^-1 P_j); as evo_rpe");
  AddEvalOptions(rpe, rpe_o.get(), "estimated trajectory (pairs are chosen on it)");
  rpe->add_option("--delta", rpe_o->config.delta, "pair spacing, in --delta-unit")
      ->check(CLI::PositiveNumber)
      ->capture_default_str();
  AddKeyword(rpe, "--delta-unit", &rpe_o->config.delta_unit,
             {{"frames", ingest::DeltaUnit::kFrames}, {"m", ingest::DeltaUnit::kMetres}},
             "--delta counts poses, or metres of the estimate's path");
  rpe->add_flag("--all-pairs", rpe_o->config.all_pairs,
                "every pose starts a pair (default: consecutive pairs)");
  rpe->callback([rpe_o] { RunEval(*rpe_o, /*rpe=*/true); });
  AddConsistencyCommand(eval);
  AddDemEvalCommand(eval);

  auto co = std::make_shared<CalibrateOptions>();
  auto* cal = app.add_subcommand(
      "calibrate",
      "Extrinsics from two trajectories of one run: the target's frame in the reference's "
      "(position alignment) and its mounting on the reference body (hand-eye AX = XB)");
  cal->add_option("--ref", co->ref, "reference trajectory (e.g. the navigation solution)")
      ->required()
      ->check(CLI::ExistingFile);
  cal->add_option("--target", co->target,
                  "trajectory of the sensor to calibrate (e.g. sonar odometry)")
      ->required()
      ->check(CLI::ExistingFile);
  AddKeyword(cal, "--format", &co->format, kFormats, kFormatHelp);
  cal->add_option("--max-diff", co->max_diff_s, "max time difference of associated poses, s")
      ->check(CLI::NonNegativeNumber)
      ->capture_default_str();
  cal->add_option("--pair-dt", co->hand_eye.pair_dt_s,
                  "hand-eye motion pairs: each pose with the first one this many seconds later")
      ->check(CLI::PositiveNumber)
      ->capture_default_str();
  cal->add_option("--pair-step", co->hand_eye.pair_step,
                  "hand-eye motion pairs: poses this many apart instead of --pair-dt (kitti "
                  "needs it)");
  cal->add_option("--min-rotation", co->hand_eye.min_rotation_deg,
                  "skip motion pairs whose reference rotates less, deg")
      ->check(CLI::Range(0.0, 149.0))
      ->capture_default_str();
  cal->add_flag("--json", co->json, "print the result as one JSON object");
  cal->callback([co] { RunCalibrate(*co); });
}

}  // namespace strata::apps
