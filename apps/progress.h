/// @file progress.h
/// @brief Progress line on stderr for long work, shown only when stderr is a terminal.
#pragma once

#include <chrono>
#include <cstdint>
#include <string>

namespace strata::apps {

/// One line, redrawn at most 10 times a second, in the work's own unit:
///   "reading survey.slog  42%  1.2 GB / 2.9 GB  350 MB/s  5 s left"
///   "writing tiles  42%  1,204 / 2,870 tiles  310 tiles/s  5 s left"
/// or, for work known only as a fraction of itself (Progress::Fraction):
///   "ingesting survey.slog  42%  1:05 elapsed  1:30 left"
/// Not thread-safe.
class Progress {
 public:
  /// `total` 0 = unknown (shows the count and rate only). `unit` "B" formats bytes
  /// (kB, MB, GB); any other unit is counted ("tiles", "records").
  Progress(std::string label, uint64_t total, std::string unit = "B");
  /// Work reported as a fraction in [0, 1] through UpdateFraction.
  static Progress Fraction(std::string label);
  ~Progress();  ///< clears the line
  Progress(Progress&&) = default;

  void Update(uint64_t done);
  void UpdateFraction(double fraction);

  /// The line for `done` of the work after `elapsed_s` (what Update draws; for tests).
  std::string Line(double done, double elapsed_s) const;

 private:
  std::string label_, unit_;
  uint64_t total_;
  bool fraction_ = false;
  bool enabled_;
  std::chrono::steady_clock::time_point start_, last_;
};

/// "42 s", "3:05", "1:02:07": a duration for a progress line.
std::string FormatDuration(double seconds);

}  // namespace strata::apps
