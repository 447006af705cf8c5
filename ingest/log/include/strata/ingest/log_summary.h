/// @file log_summary.h
/// @brief One pass over a log: counts per record type and source, time span, problems.
#pragma once

#include <cstdint>
#include <functional>
#include <map>
#include <optional>
#include <string>
#include <vector>

#include "strata/ingest/log_reader.h"

namespace strata::ingest {

/// Counts and time span of one group of records (a payload type, or a source).
struct RecordStats {
  uint64_t count = 0;
  uint64_t bytes = 0;    ///< frame bytes, prefix included
  double first_t_s = 0;  ///< smallest finite timestamp
  double last_t_s = 0;   ///< largest finite timestamp
  /// Mean rate over the span, Hz (count - 1 intervals); 0 for fewer than 2 records.
  double RateHz() const;
};

/// What `strata log info` reports.
struct LogSummary {
  proto::LogHeader header;
  uint32_t format_version = 0;
  uint64_t file_bytes = 0;  ///< bytes read
  uint64_t records = 0;
  std::optional<double> first_t_s, last_t_s;
  std::map<std::string, RecordStats> by_type;      ///< "imu", "multibeam", ...
  std::map<std::string, RecordStats> by_source;    ///< LogRecord.source
  std::map<std::string, std::string> source_type;  ///< the payload type seen first per source
  // Problems found (none of these stop reading).
  uint64_t non_finite_times = 0;     ///< t is NaN or infinite
  uint64_t backwards_in_source = 0;  ///< t smaller than the source's previous t
  uint64_t empty_payloads = 0;       ///< no payload set (e.g. a newer record type)
  uint64_t truncated_bytes = 0;
  uint64_t truncated_offset = 0;
  std::vector<SkippedRange> skipped;
  std::string sha256;          ///< of the whole file, if computed
  std::optional<Error> error;  ///< the corrupt record that stopped reading, if any
};

/// Reads `reader` to the end (or to its first error) and summarizes it. `progress`,
/// if set, is called now and then with the byte offset reached.
LogSummary Summarize(LogReader& reader,
                     const std::function<void(uint64_t offset)>& progress = nullptr);

}  // namespace strata::ingest
