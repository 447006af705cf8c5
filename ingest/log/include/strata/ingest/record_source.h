/// @file record_source.h
/// @brief The record-source seam: where the records of a vehicle's log enter Strata.
///
/// Everything after a record source (poses, scan preparation, registration, integration)
/// sees proto::LogRecord only. Strata's own log (LogReader) is one source; an importer of a
/// vendor's format (Kongsberg .kmall, Teledyne .s7k, GSF, a ROS 2 bag) is another: it
/// translates its datagrams into the same records and reports its problems the same way
/// (a clear error naming the file and byte offset, or a skipped range with skip_corrupt).
#pragma once

#include <cstdint>
#include <string>
#include <vector>

#include "strata/log.pb.h"
#include "strata/result.h"

namespace strata::ingest {

/// A byte range that --skip-corrupt jumped over, and why.
struct SkippedRange {
  uint64_t offset = 0;
  uint64_t bytes = 0;
  std::string reason;  ///< the error at the start of the range
};

/// Log records in the order they were logged, one per Next(). Not thread-safe.
class RecordSource {
 public:
  virtual ~RecordSource() = default;

  /// The vehicle, site, sensors and their extrinsics.
  virtual const proto::LogHeader& header() const = 0;
  /// Reads the next record into `record`. @return true: a record; false: the end.
  /// Errors (kCorrupt, kIo, ...) name the file and byte offset; the source stops there.
  virtual Result<bool> Next(proto::LogRecord& record) = 0;
  /// Bytes of the source consumed so far (for progress against the file's size).
  virtual uint64_t offset() const = 0;
  /// Bytes at the end that did not form a complete record (dropped, not an error).
  virtual uint64_t truncated_bytes() const = 0;
  /// What skip_corrupt jumped over.
  virtual const std::vector<SkippedRange>& skipped() const = 0;
  /// Lower-case hex SHA-256 of the whole source file (the versions' provenance, and the
  /// key by which an interrupted ingest resumes): once the end is reached, if asked for
  /// when the source was opened; else empty.
  virtual std::string sha256_hex() const = 0;
};

}  // namespace strata::ingest
