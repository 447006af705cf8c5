/// @file log_reader.h
/// @brief Streaming reader of vehicle logs: constant memory for any file size.
#pragma once

#include <cstdint>
#include <istream>
#include <memory>
#include <string>
#include <vector>

#include "strata/ingest/log_format.h"
#include "strata/ingest/record_source.h"
#include "strata/log.pb.h"
#include "strata/result.h"

namespace strata::ingest {

/// Reader settings; every field has a usable default.
struct LogReaderOptions {
  /// Resynchronize past corrupt records (bad CRC, bad length, unparsable payload) and
  /// report them in LogReader::skipped() instead of stopping with an error.
  bool skip_corrupt = false;
  /// Hash every byte read (SHA-256), available from sha256_hex() once the end is reached.
  bool compute_sha256 = false;
  /// Bytes per read from the file.
  size_t chunk_bytes = 1u << 20;
  /// False with a reason naming the field for a value out of range (FromStream checks it).
  bool IsValid(std::string* why) const;
};

/// Reads the preamble and header on Open, then one record per Next().
/// Memory is bounded by one record (kMaxRecordBytes) plus one read chunk.
/// Not thread-safe; one reader per thread.
class LogReader final : public RecordSource {
 public:
  /// Opens `path` and reads its magic, version and header.
  /// Errors: kIo (cannot open), kCorrupt (bad magic or header frame), kTruncated (ends
  /// inside the preamble or header), kUnsupported (format version newer than ours).
  static Result<std::unique_ptr<LogReader>> Open(const std::string& path,
                                                 LogReaderOptions options = {});
  /// Same, over any stream (`name` appears in messages).
  static Result<std::unique_ptr<LogReader>> FromStream(std::unique_ptr<std::istream> in,
                                                       std::string name,
                                                       LogReaderOptions options = {});
  /// Same, over bytes in memory (copied).
  static Result<std::unique_ptr<LogReader>> FromBytes(std::string bytes,
                                                      LogReaderOptions options = {});

  ~LogReader() override;
  LogReader(const LogReader&) = delete;
  LogReader& operator=(const LogReader&) = delete;

  const proto::LogHeader& header() const override { return header_; }
  uint32_t format_version() const { return format_version_; }

  /// Reads the next record into `record`.
  /// @return true: a record; false: the end (clean, or a truncated tail: see
  ///   truncated_bytes()). Error (kCorrupt, kIo): a bad record without skip_corrupt;
  ///   the reader stops there and every later call returns the same error.
  Result<bool> Next(proto::LogRecord& record) override;

  /// Byte offset of the frame of the record last returned by Next().
  uint64_t record_offset() const { return record_offset_; }
  /// Records returned so far.
  uint64_t records() const { return records_; }
  /// Bytes consumed so far (the file offset reached).
  uint64_t offset() const override;
  /// Bytes at the end that did not form a complete frame (dropped, not an error).
  uint64_t truncated_bytes() const override { return truncated_bytes_; }
  /// Offset where the truncated tail starts (valid if truncated_bytes() > 0).
  uint64_t truncated_offset() const { return truncated_offset_; }
  /// What skip_corrupt jumped over.
  const std::vector<SkippedRange>& skipped() const override { return skipped_; }
  /// Lower-case hex SHA-256 of the whole file; empty unless compute_sha256 and the end
  /// was reached.
  std::string sha256_hex() const override;

 public:
  class Window;  ///< implementation detail (the sliding input buffer)

 private:
  LogReader(std::unique_ptr<std::istream> in, std::string name, LogReaderOptions options);
  Result<void> ReadPreamble();
  /// Skips past corrupt bytes at the window start to the next valid frame (or the end).
  void Resync(const Error& why, proto::LogRecord& scratch);

  std::string name_;
  LogReaderOptions options_;
  std::unique_ptr<Window> window_;
  proto::LogHeader header_;
  uint32_t format_version_ = 0;
  uint64_t record_offset_ = 0;
  uint64_t records_ = 0;
  uint64_t truncated_bytes_ = 0;
  uint64_t truncated_offset_ = 0;
  std::vector<SkippedRange> skipped_;
  std::unique_ptr<Error> failed_;
  bool at_end_ = false;
  std::string sha256_;
};

}  // namespace strata::ingest
