#include "progress.h"

#include <unistd.h>

#include <algorithm>
#include <cmath>
#include <cstdio>

namespace strata::apps {
namespace {

/// A count with thousands separators, or bytes with a decimal prefix.
std::string Amount(double v, const std::string& unit) {
  if (unit != "B") {
    std::string digits = std::to_string(static_cast<uint64_t>(std::max(0.0, v)));
    for (int i = static_cast<int>(digits.size()) - 3; i > 0; i -= 3) digits.insert(i, ",");
    return digits;
  }
  const char* prefixes[] = {"B", "kB", "MB", "GB", "TB"};
  int i = 0;
  while (v >= 1000 && i < 4) {
    v /= 1000;
    ++i;
  }
  char buf[32];
  std::snprintf(buf, sizeof buf, i == 0 ? "%.0f %s" : "%.1f %s", v, prefixes[i]);
  return buf;
}

std::string WithUnit(double v, const std::string& unit) {
  return unit == "B" ? Amount(v, unit) : Amount(v, unit) + " " + unit;
}

}  // namespace

std::string FormatDuration(double s) {
  if (!(s >= 0) || s > 1e7) return "?";
  const auto t = static_cast<long long>(std::lround(s));
  char buf[32];
  if (t < 60)
    std::snprintf(buf, sizeof buf, "%lld s", t);
  else if (t < 3600)
    std::snprintf(buf, sizeof buf, "%lld:%02lld", t / 60, t % 60);
  else
    std::snprintf(buf, sizeof buf, "%lld:%02lld:%02lld", t / 3600, t / 60 % 60, t % 60);
  return buf;
}

Progress::Progress(std::string label, uint64_t total, std::string unit)
    : label_(std::move(label)),
      unit_(std::move(unit)),
      total_(total),
      enabled_(isatty(STDERR_FILENO) == 1),
      start_(std::chrono::steady_clock::now()),
      last_(start_) {}

Progress Progress::Fraction(std::string label) {
  Progress p(std::move(label), 1000, "");
  p.fraction_ = true;
  return p;
}

Progress::~Progress() {
  if (enabled_) std::fprintf(stderr, "\r\033[K");
}

std::string Progress::Line(double done, double secs) const {
  std::string line = label_;
  const double total = static_cast<double>(total_);
  const double f = total > 0 ? std::clamp(done / total, 0.0, 1.0) : 0;
  char pct[16];
  std::snprintf(pct, sizeof pct, "  %3.0f%%", 100 * f);
  // Time left from the mean rate so far, once there is enough to go on.
  const std::string left =
      total > 0 && f > 0.01 && secs > 1 ? "  " + FormatDuration(secs * (1 - f) / f) + " left" : "";
  if (fraction_) return line + pct + "  " + FormatDuration(secs) + " elapsed" + left;
  const std::string rate = secs > 0.5 ? "  " + WithUnit(done / secs, unit_) + "/s" : "";
  if (total_ == 0) return line + "  " + WithUnit(done, unit_) + rate;
  return line + pct + "  " + Amount(done, unit_) + " / " + WithUnit(total, unit_) + rate + left;
}

void Progress::Update(uint64_t done) {
  if (!enabled_) return;
  const auto now = std::chrono::steady_clock::now();
  if (now - last_ < std::chrono::milliseconds(100)) return;
  last_ = now;
  const double secs = std::chrono::duration<double>(now - start_).count();
  std::fprintf(stderr, "\r\033[K%s", Line(static_cast<double>(done), secs).c_str());
  std::fflush(stderr);
}

void Progress::UpdateFraction(double fraction) {
  Update(static_cast<uint64_t>(std::llround(std::clamp(fraction, 0.0, 1.0) * 1000)));
}

}  // namespace strata::apps
