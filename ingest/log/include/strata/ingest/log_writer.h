/// @file log_writer.h
/// @brief Writes vehicle logs (magic, version, header frame, record frames).
#pragma once

#include <cstdint>
#include <cstdio>
#include <memory>
#include <string>
#include <vector>

#include "strata/ingest/log_format.h"
#include "strata/log.pb.h"
#include "strata/result.h"

namespace strata::ingest {

/// Appends records to a new log file. Output is deterministic for the same records.
/// Not thread-safe.
class LogWriter {
 public:
  /// Creates (truncates) `path` and writes the preamble and `header` (its
  /// format_version is set to kLogFormatVersion). Errors: kIo.
  static Result<std::unique_ptr<LogWriter>> Open(const std::string& path, proto::LogHeader header);
  ~LogWriter();  ///< closes the file, ignoring errors: call Close() to see them
  LogWriter(const LogWriter&) = delete;
  LogWriter& operator=(const LogWriter&) = delete;

  /// Appends one record. Errors: kInvalidArgument (no timestamp, or larger than
  /// kMaxRecordBytes), kIo (e.g. disk full: the records before stay readable).
  Result<void> Write(const proto::LogRecord& record);
  /// Flushes buffered records to the operating system. Errors: kIo.
  Result<void> Flush();
  /// Flushes and closes. Errors: kIo.
  Result<void> Close();

  uint64_t records_written() const { return records_; }
  uint64_t bytes_written() const { return bytes_; }

 private:
  LogWriter(std::FILE* file, std::string path) : file_(file), path_(std::move(path)) {}
  Result<void> WriteBytes(const std::string& bytes);

  std::FILE* file_ = nullptr;
  std::string path_;
  std::string frame_;  // reused buffer
  uint64_t records_ = 0;
  uint64_t bytes_ = 0;
};

/// The bytes of a complete log (preamble, header, records) in memory: for tests and
/// small tools. Same encoding as LogWriter.
std::string EncodeLog(proto::LogHeader header, const std::vector<proto::LogRecord>& records);

}  // namespace strata::ingest
