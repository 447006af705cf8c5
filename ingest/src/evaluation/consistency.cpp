#include "strata/ingest/consistency.h"

#include <Eigen/Dense>
#include <algorithm>
#include <cmath>
#include <map>
#include <numbers>
#include <optional>
#include <unordered_map>

#include "strata/ingest/scan_loop.h"

namespace strata::ingest {

namespace {

constexpr double kDeg = std::numbers::pi / 180;

/// Difference of two angles (radians), in (-pi, pi].
double AngleDiff(double a, double b) {
  double d = std::fmod(a - b, 2 * std::numbers::pi);
  if (d > std::numbers::pi) d -= 2 * std::numbers::pi;
  if (d <= -std::numbers::pi) d += 2 * std::numbers::pi;
  return d;
}

/// Sums for a least-squares plane about a cell centre.
struct PlaneSums {
  double n = 0, sx = 0, sy = 0, sz = 0, sxx = 0, sxy = 0, syy = 0, sxz = 0, syz = 0;
  void Add(double x, double y, double z) {
    n += 1;
    sx += x;
    sy += y;
    sz += z;
    sxx += x * x;
    sxy += x * y;
    syy += y * y;
    sxz += x * z;
    syz += y * z;
  }
};

struct CellHeight {
  double z = 0;
  bool steep = false;
};

/// The plane's height at the centre, or nullopt when the points do not spread in 2D
/// (a single line of soundings across the cell cannot tell height from slope).
std::optional<CellHeight> FitCell(const PlaneSums& s, double cell_m, double max_slope) {
  const double mx = s.sx / s.n, my = s.sy / s.n;
  Eigen::Matrix2d cov;
  cov << s.sxx / s.n - mx * mx, s.sxy / s.n - mx * my, s.sxy / s.n - mx * my, s.syy / s.n - my * my;
  const double min_var = Eigen::SelfAdjointEigenSolver<Eigen::Matrix2d>(cov).eigenvalues()(0);
  if (!(min_var >= (0.1 * cell_m) * (0.1 * cell_m))) return std::nullopt;
  Eigen::Matrix3d a;
  a << s.sxx, s.sxy, s.sx, s.sxy, s.syy, s.sy, s.sx, s.sy, s.n;
  const Eigen::Vector3d b(s.sxz, s.syz, s.sz);
  const Eigen::Vector3d p = a.ldlt().solve(b);
  if (!p.allFinite()) return std::nullopt;
  return CellHeight{p(2), std::hypot(p(0), p(1)) > max_slope};
}

int64_t CellKey(int64_t ix, int64_t iy) { return (ix << 32) ^ (iy & 0xffffffffLL); }

}  // namespace

std::vector<ConsistencyPass> SplitPasses(const PoseTrajectory& poses, const ConsistencyOptions& o) {
  std::vector<ConsistencyPass> out;
  if (poses.size() < 2) return out;
  const double t0 = poses.front_time(), t1 = poses.back_time();
  auto pos = [&](double t) { return poses.At(std::clamp(t, t0, t1), 1e12)->p_map; };
  // Course over ground over +-2 s; none when the vehicle is (nearly) still.
  auto course = [&](double t) -> std::optional<double> {
    const Eigen::Vector3d d = pos(t + 2) - pos(t - 2);
    if (std::hypot(d.x(), d.y()) < 0.5) return std::nullopt;
    return std::atan2(d.x(), d.y());  // clockwise from north (ENU: x east, y north)
  };
  ConsistencyPass cur;
  cur.t0_s = t0;
  double sx = 0, sy = 0;
  int n = 0;
  Eigen::Vector3d prev = pos(t0);
  auto close = [&](double t) {
    cur.t1_s = t;
    cur.course_deg = n ? std::fmod(std::atan2(sx, sy) / kDeg + 360, 360) : 0;
    cur.used = cur.length_m >= o.min_pass_length_m;
    out.push_back(cur);
    cur = ConsistencyPass{};
    cur.id = static_cast<int>(out.size());
    cur.t0_s = t;
    sx = sy = 0;
    n = 0;
  };
  for (double t = t0; t < t1; t += 1.0) {
    const auto c = course(t);
    if (c && n > 0 && std::abs(AngleDiff(*c, std::atan2(sx, sy))) > o.pass_turn_deg * kDeg)
      close(t);
    if (c) {
      sx += std::sin(*c);
      sy += std::cos(*c);
      ++n;
    }
    const Eigen::Vector3d p = pos(std::min(t + 1.0, t1));
    cur.length_m += std::hypot(p.x() - prev.x(), p.y() - prev.y());
    prev = p;
  }
  close(t1);
  return out;
}

Result<std::vector<TimedPoints>> TimedPointsByPass(const std::string& log_path,
                                                   const PoseTrajectory& poses,
                                                   std::vector<ConsistencyPass>& passes,
                                                   const ScanPrepOptions& prep_config,
                                                   ScanPrepStats* stats) {
  std::vector<double> starts;
  for (const auto& p : passes) starts.push_back(p.t0_s);
  std::vector<TimedPoints> out(passes.size());
  // The scans as ingest prepares them (a record logged twice once), binned by pass.
  auto done = PrepareLogScans(
      log_path, poses,
      [&](const PreparedScan& scan) {
        const auto it = std::upper_bound(starts.begin(), starts.end(), scan.t_s);
        if (it == starts.begin()) return;  // before the first pass
        const size_t k = static_cast<size_t>(it - starts.begin()) - 1;
        if (!passes[k].used) return;
        ++passes[k].scans;
        passes[k].points += scan.points_map.size();
        out[k].points.insert(out[k].points.end(), scan.points_map.begin(), scan.points_map.end());
        out[k].t_s.insert(out[k].t_s.end(), scan.points_map.size(), scan.t_s);
        out[k].origins.insert(out[k].origins.end(), scan.points_map.size(),
                              scan.origin_map.cast<float>());
      },
      prep_config);
  if (!done) return done.error();
  if (stats) *stats = done->stats;
  return out;
}

Result<std::vector<std::vector<Eigen::Vector3f>>> PointsByPass(const std::string& log_path,
                                                               const PoseTrajectory& poses,
                                                               std::vector<ConsistencyPass>& passes,
                                                               const ScanPrepOptions& prep) {
  auto timed = TimedPointsByPass(log_path, poses, passes, prep);
  if (!timed) return timed.error();
  std::vector<std::vector<Eigen::Vector3f>> out;
  out.reserve(timed->size());
  for (auto& t : *timed) out.push_back(std::move(t.points));
  return out;
}

Result<ConsistencyReport> EvaluateConsistency(const std::string& log_path,
                                              const PoseTrajectory& poses,
                                              const ConsistencyOptions& o) {
  if (std::string why; !o.IsValid(&why))
    return MakeError(ErrorCode::kInvalidArgument, "consistency options: " + why);
  if (poses.size() < 2)
    return MakeError(ErrorCode::kInvalidArgument, "consistency: the trajectory has no poses");
  ConsistencyReport report;
  report.passes = SplitPasses(poses, o);
  auto points = PointsByPass(log_path, poses, report.passes, o.prep);
  if (!points) return points.error();
  std::vector<std::unordered_map<int64_t, PlaneSums>> cells(report.passes.size());
  for (size_t k = 0; k < points->size(); ++k)
    for (const auto& p : (*points)[k]) {
      const int64_t ix = static_cast<int64_t>(std::floor(p.x() / o.cell_m));
      const int64_t iy = static_cast<int64_t>(std::floor(p.y() / o.cell_m));
      cells[k][CellKey(ix, iy)].Add(p.x() - (static_cast<double>(ix) + 0.5) * o.cell_m,
                                    p.y() - (static_cast<double>(iy) + 0.5) * o.cell_m, p.z());
    }
  points->clear();

  // Heights per cell, per pass (in pass order), sorted by cell for a deterministic report.
  std::map<int64_t, std::vector<CellHeight>> heights;
  for (const auto& pass_cells : cells)
    for (const auto& [key, sums] : pass_cells) {
      if (sums.n < o.min_points) continue;
      if (auto h = FitCell(sums, o.cell_m, o.max_slope)) heights[key].push_back(*h);
    }
  std::vector<double> abs_d;
  double sum_sq = 0;
  for (const auto& [key, hs] : heights) {
    if (hs.size() < 2) continue;
    std::vector<double> z;
    for (const auto& h : hs)
      if (!h.steep) z.push_back(h.z);
    if (z.size() < 2) {
      ++report.steep_cells;
      continue;
    }
    ++report.cells;
    for (size_t i = 0; i < z.size(); ++i)
      for (size_t j = i + 1; j < z.size(); ++j) {
        const double d = z[i] - z[j];
        sum_sq += d * d;
        abs_d.push_back(std::abs(d));
      }
  }
  if (abs_d.empty())
    return MakeError(ErrorCode::kNotFound, "consistency: no two passes of " + log_path +
                                               " overlap on a cell of " + std::to_string(o.cell_m) +
                                               " m with " + std::to_string(o.min_points) +
                                               " soundings each");
  report.pairs = abs_d.size();
  report.rms_m = std::sqrt(sum_sq / static_cast<double>(abs_d.size()));
  auto quantile = [&](double q) {
    const size_t i =
        std::min(abs_d.size() - 1, static_cast<size_t>(q * static_cast<double>(abs_d.size())));
    std::nth_element(abs_d.begin(), abs_d.begin() + static_cast<std::ptrdiff_t>(i), abs_d.end());
    return abs_d[i];
  };
  report.median_abs_m = quantile(0.5);
  report.p95_abs_m = quantile(0.95);
  report.overlap_area_m2 = static_cast<double>(report.cells) * o.cell_m * o.cell_m;
  return report;
}

}  // namespace strata::ingest
