#include "strata/ingest/log_writer.h"

#include <cerrno>
#include <cmath>
#include <cstring>

namespace strata::ingest {
namespace {

std::string Preamble() {
  std::string out(kLogMagic);
  out.resize(kLogPreambleBytes);
  StoreLe32(kLogFormatVersion, reinterpret_cast<uint8_t*>(out.data() + kLogMagic.size()));
  return out;
}

}  // namespace

Result<std::unique_ptr<LogWriter>> LogWriter::Open(const std::string& path,
                                                   proto::LogHeader header) {
  std::FILE* file = std::fopen(path.c_str(), "wb");
  if (!file) {
    return MakeError(ErrorCode::kIo,
                     "cannot create log '" + path + "': " + std::string(std::strerror(errno)));
  }
  std::setvbuf(file, nullptr, _IOFBF, 1u << 20);
  std::unique_ptr<LogWriter> writer(new LogWriter(file, path));
  header.set_format_version(kLogFormatVersion);
  std::string bytes = Preamble();
  AppendFrame(header, bytes);
  if (auto r = writer->WriteBytes(bytes); !r) return r.error();
  return writer;
}

LogWriter::~LogWriter() {
  if (file_) std::fclose(file_);
}

Result<void> LogWriter::WriteBytes(const std::string& bytes) {
  if (!file_) return MakeError(ErrorCode::kIo, path_ + ": log already closed");
  if (std::fwrite(bytes.data(), 1, bytes.size(), file_) != bytes.size()) {
    return MakeError(ErrorCode::kIo, path_ + ": write failed at byte offset " +
                                         std::to_string(bytes_) + ": " + std::strerror(errno));
  }
  bytes_ += bytes.size();
  return {};
}

Result<void> LogWriter::Write(const proto::LogRecord& record) {
  if (!record.has_t()) {
    return MakeError(ErrorCode::kInvalidArgument, "log record without a timestamp");
  }
  if (!std::isfinite(record.t())) {
    return MakeError(ErrorCode::kInvalidArgument, "log record whose timestamp is not finite");
  }
  if (record.ByteSizeLong() > kMaxRecordBytes) {
    return MakeError(ErrorCode::kInvalidArgument,
                     "log record of " + std::to_string(record.ByteSizeLong()) +
                         " bytes exceeds the frame limit of " + std::to_string(kMaxRecordBytes));
  }
  frame_.clear();
  AppendFrame(record, frame_);
  if (auto r = WriteBytes(frame_); !r) return r;
  ++records_;
  return {};
}

Result<void> LogWriter::Flush() {
  if (file_ && std::fflush(file_) != 0) {
    return MakeError(ErrorCode::kIo, path_ + ": flush failed: " + std::strerror(errno));
  }
  return {};
}

Result<void> LogWriter::Close() {
  if (!file_) return {};
  const bool flushed = std::fflush(file_) == 0;
  const int err = errno;
  const bool closed = std::fclose(file_) == 0;
  file_ = nullptr;
  if (!flushed || !closed) {
    return MakeError(ErrorCode::kIo,
                     path_ + ": close failed: " + std::strerror(flushed ? errno : err));
  }
  return {};
}

std::string EncodeLog(proto::LogHeader header, const std::vector<proto::LogRecord>& records) {
  header.set_format_version(kLogFormatVersion);
  std::string out = Preamble();
  AppendFrame(header, out);
  for (const auto& r : records) AppendFrame(r, out);
  return out;
}

}  // namespace strata::ingest
