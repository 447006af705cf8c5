/// @file progress.h
/// @brief Progress line on stderr for long work, shown only when stderr is a terminal.
#pragma once

#include <chrono>
#include <cstdint>
#include <string>

namespace strata::apps {

/// "label  42% 1.2/2.9 GB 350 MB/s" redrawn at most 10 times a second. Not thread-safe.
class Progress {
 public:
  /// `total` 0 = unknown (shows the count only). `unit` "B" formats bytes.
  Progress(std::string label, uint64_t total, std::string unit = "B");
  ~Progress();  ///< clears the line
  void Update(uint64_t done);

 private:
  std::string label_, unit_;
  uint64_t total_;
  bool enabled_;
  std::chrono::steady_clock::time_point start_, last_;
};

}  // namespace strata::apps
