#include "progress.h"

#include <unistd.h>

#include <cstdio>

namespace strata::apps {
namespace {

std::string Human(double v, const std::string& unit) {
  if (unit != "B") return std::to_string(static_cast<uint64_t>(v)) + " " + unit;
  const char* prefixes[] = {"B", "kB", "MB", "GB", "TB"};
  int i = 0;
  while (v >= 1000 && i < 4) {
    v /= 1000;
    ++i;
  }
  char buf[32];
  std::snprintf(buf, sizeof buf, "%.1f %s", v, prefixes[i]);
  return buf;
}

}  // namespace

Progress::Progress(std::string label, uint64_t total, std::string unit)
    : label_(std::move(label)),
      unit_(std::move(unit)),
      total_(total),
      enabled_(isatty(STDERR_FILENO) == 1),
      start_(std::chrono::steady_clock::now()),
      last_(start_) {}

Progress::~Progress() {
  if (enabled_) std::fprintf(stderr, "\r\033[K");
}

void Progress::Update(uint64_t done) {
  if (!enabled_) return;
  const auto now = std::chrono::steady_clock::now();
  if (now - last_ < std::chrono::milliseconds(100)) return;
  last_ = now;
  const double secs = std::chrono::duration<double>(now - start_).count();
  const std::string rate = secs > 0 ? Human(static_cast<double>(done) / secs, unit_) + "/s" : "";
  if (total_ > 0) {
    std::fprintf(stderr, "\r\033[K%s %3.0f%% %s / %s  %s", label_.c_str(),
                 100.0 * static_cast<double>(done) / static_cast<double>(total_),
                 Human(static_cast<double>(done), unit_).c_str(),
                 Human(static_cast<double>(total_), unit_).c_str(), rate.c_str());
  } else {
    std::fprintf(stderr, "\r\033[K%s %s  %s", label_.c_str(),
                 Human(static_cast<double>(done), unit_).c_str(), rate.c_str());
  }
  std::fflush(stderr);
}

}  // namespace strata::apps
