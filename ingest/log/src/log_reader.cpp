#include "strata/ingest/log_reader.h"

#include <openssl/evp.h>

#include <algorithm>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <sstream>

namespace strata::ingest {
namespace {

enum class FrameStatus { kOk, kEnd, kIncomplete };

// First payload byte of every record: the tag of field 1 (`optional double t`, fixed64).
constexpr uint8_t kRecordFirstByte = 0x09;
constexpr uint32_t kMinRecordBytes = 9;

}  // namespace

/// A sliding window over the input: bytes [offset(), offset() + available()) are in memory.
class LogReader::Window {
 public:
  Window(std::unique_ptr<std::istream> in, size_t chunk, bool sha)
      : in_(std::move(in)), chunk_(std::max<size_t>(chunk, 4096)) {
    if (sha) {
      sha_ = EVP_MD_CTX_new();
      EVP_DigestInit_ex(sha_, EVP_sha256(), nullptr);
    }
  }
  ~Window() {
    if (sha_) EVP_MD_CTX_free(sha_);
  }

  /// Makes at least `n` bytes available unless the input ends first; returns available().
  size_t Ensure(size_t n) {
    if (end_ - begin_ >= n || eof_) return end_ - begin_;
    if (begin_ > 0) {
      std::memmove(buf_.data(), buf_.data() + begin_, end_ - begin_);
      end_ -= begin_;
      begin_ = 0;
    }
    while (end_ < n && !eof_) {
      // Grow as data arrives (doubling), so a corrupt length costs no more memory than
      // the bytes that really follow it.
      if (buf_.size() == end_)
        buf_.resize(std::min(std::max(n, chunk_), end_ + std::max(chunk_, end_)));
      in_->read(reinterpret_cast<char*>(buf_.data() + end_),
                static_cast<std::streamsize>(buf_.size() - end_));
      const auto got = static_cast<size_t>(in_->gcount());
      if (sha_ && got > 0) EVP_DigestUpdate(sha_, buf_.data() + end_, got);
      end_ += got;
      if (in_->bad()) io_error_ = true;
      if (!*in_ || got == 0) eof_ = true;
    }
    return end_ - begin_;
  }
  const uint8_t* data() const { return buf_.data() + begin_; }
  size_t available() const { return end_ - begin_; }
  void Consume(size_t n) {
    n = std::min(n, available());
    begin_ += n;
    offset_ += n;
  }
  uint64_t offset() const { return offset_; }
  bool io_error() const { return io_error_; }
  std::string FinishSha256() {
    if (!sha_ || !eof_) return {};
    unsigned char md[EVP_MAX_MD_SIZE];
    unsigned int len = 0;
    EVP_DigestFinal_ex(sha_, md, &len);
    EVP_MD_CTX_free(sha_);
    sha_ = nullptr;
    static const char* kHex = "0123456789abcdef";
    std::string hex;
    for (unsigned i = 0; i < len; ++i) {
      hex += kHex[md[i] >> 4];
      hex += kHex[md[i] & 15];
    }
    return hex;
  }

 private:
  std::unique_ptr<std::istream> in_;
  size_t chunk_;
  std::vector<uint8_t> buf_;
  size_t begin_ = 0, end_ = 0;
  uint64_t offset_ = 0;
  bool eof_ = false, io_error_ = false;
  EVP_MD_CTX* sha_ = nullptr;
};

namespace {

/// Checks the frame at window position `pos`; on kOk fills `record` and `frame_bytes`.
Result<FrameStatus> CheckFrameAt(LogReader::Window& w, size_t pos, proto::LogRecord& record,
                                 size_t& frame_bytes) {
  size_t avail = w.Ensure(pos + kFrameHeaderBytes);
  if (avail < pos) return FrameStatus::kIncomplete;
  if (avail == pos) return FrameStatus::kEnd;
  if (avail < pos + kFrameHeaderBytes) return FrameStatus::kIncomplete;
  const uint32_t length = LoadLe32(w.data() + pos);
  if (length > kMaxRecordBytes) {
    return MakeError(ErrorCode::kCorrupt, "bad record length " + std::to_string(length) +
                                              " at byte offset " +
                                              std::to_string(w.offset() + pos) + " (limit " +
                                              std::to_string(kMaxRecordBytes) + ")");
  }
  avail = w.Ensure(pos + kFrameHeaderBytes + length);
  if (avail < pos + kFrameHeaderBytes + length) return FrameStatus::kIncomplete;
  auto decoded = DecodeFrame(w.data() + pos, kFrameHeaderBytes + length, record, w.offset() + pos);
  if (!decoded) return decoded.error();
  frame_bytes = kFrameHeaderBytes + length;
  return FrameStatus::kOk;
}

}  // namespace

LogReader::LogReader(std::unique_ptr<std::istream> in, std::string name, LogReaderOptions options)
    : name_(std::move(name)),
      options_(options),
      window_(
          std::make_unique<Window>(std::move(in), options.chunk_bytes, options.compute_sha256)) {}

LogReader::~LogReader() = default;

uint64_t LogReader::offset() const { return window_->offset(); }

Result<std::unique_ptr<LogReader>> LogReader::Open(const std::string& path,
                                                   LogReaderOptions options) {
  if (std::string why; !options.IsValid(&why))
    return MakeError(ErrorCode::kInvalidArgument, "log reader options: " + why);
  // A log is a file: it is read more than once and its size is its progress. A FIFO or a
  // device (/dev/zero) would be read once, or forever.
  std::error_code ec;
  const auto type = std::filesystem::status(path, ec).type();
  if (!ec && type != std::filesystem::file_type::regular) {
    const char* what =
        type == std::filesystem::file_type::directory ? "a directory"
        : type == std::filesystem::file_type::fifo    ? "a FIFO (pipe)"
        : type == std::filesystem::file_type::character || type == std::filesystem::file_type::block
            ? "a device"
            : "not a regular file";
    return MakeError(ErrorCode::kInvalidArgument,
                     "log '" + path + "' is " + what + ": a log must be a regular file");
  }
  auto in = std::make_unique<std::ifstream>(path, std::ios::binary);
  if (!*in) {
    return MakeError(ErrorCode::kIo,
                     "cannot open log '" + path + "': " + std::string(std::strerror(errno)));
  }
  return FromStream(std::move(in), path, options);
}

Result<std::unique_ptr<LogReader>> LogReader::FromBytes(std::string bytes,
                                                        LogReaderOptions options) {
  return FromStream(std::make_unique<std::istringstream>(std::move(bytes)), "<memory>", options);
}

Result<std::unique_ptr<LogReader>> LogReader::FromStream(std::unique_ptr<std::istream> in,
                                                         std::string name,
                                                         LogReaderOptions options) {
  if (std::string why; !options.IsValid(&why))
    return MakeError(ErrorCode::kInvalidArgument, "log reader options: " + why);
  std::unique_ptr<LogReader> reader(new LogReader(std::move(in), std::move(name), options));
  if (auto r = reader->ReadPreamble(); !r) {
    return MakeError(r.error().code, reader->name_ + ": " + r.error().message);
  }
  return reader;
}

Result<void> LogReader::ReadPreamble() {
  Window& w = *window_;
  const size_t avail = w.Ensure(kLogPreambleBytes);
  const size_t magic_seen = std::min(avail, kLogMagic.size());
  if (std::memcmp(w.data(), kLogMagic.data(), magic_seen) != 0) {
    return MakeError(ErrorCode::kCorrupt, "not a Strata vehicle log (bad magic at byte offset 0)");
  }
  if (avail < kLogPreambleBytes) {
    return MakeError(ErrorCode::kTruncated,
                     "log ends inside its preamble (" + std::to_string(avail) + " bytes)");
  }
  format_version_ = LoadLe32(w.data() + kLogMagic.size());
  if (format_version_ == 0 || format_version_ > kLogFormatVersion) {
    return MakeError(ErrorCode::kUnsupported,
                     "log format version " + std::to_string(format_version_) +
                         " at byte offset 8 is not supported (this reader: 1.." +
                         std::to_string(kLogFormatVersion) + ")");
  }
  w.Consume(kLogPreambleBytes);
  // The header frame: like a record frame, but a LogHeader payload.
  size_t have = w.Ensure(kFrameHeaderBytes);
  if (have < kFrameHeaderBytes) {
    return MakeError(ErrorCode::kTruncated, "log ends before its header frame (byte offset 12)");
  }
  const uint32_t length = LoadLe32(w.data());
  if (length <= kMaxRecordBytes) have = w.Ensure(kFrameHeaderBytes + length);
  auto decoded = DecodeFrame(w.data(), std::min<size_t>(have, kFrameHeaderBytes + size_t{length}),
                             header_, w.offset());
  if (!decoded) {
    return MakeError(decoded.error().code, "log header: " + decoded.error().message);
  }
  if (header_.format_version() != format_version_) {
    return MakeError(ErrorCode::kCorrupt,
                     "log header says format version " + std::to_string(header_.format_version()) +
                         " but the preamble says " + std::to_string(format_version_));
  }
  w.Consume(kFrameHeaderBytes + length);
  return {};
}

void LogReader::Resync(const Error& why, proto::LogRecord& scratch) {
  Window& w = *window_;
  const uint64_t start = w.offset();
  const bool incomplete = why.code == ErrorCode::kTruncated;
  auto finish = [&](bool found) {
    const uint64_t bytes = w.offset() - start;
    if (!found && incomplete) {
      truncated_offset_ = start;
      truncated_bytes_ = bytes;
    } else {
      skipped_.push_back({start, bytes, why.message});
    }
  };
  size_t n = 0;
  // Fast path: only the payload is damaged; the frame after it (or the end) is intact.
  if (!incomplete && w.Ensure(kFrameHeaderBytes) >= kFrameHeaderBytes) {
    const uint32_t length = LoadLe32(w.data());
    if (length <= kMaxRecordBytes) {
      auto next = CheckFrameAt(w, kFrameHeaderBytes + length, scratch, n);
      if (next.ok() && *next != FrameStatus::kIncomplete) {
        w.Consume(kFrameHeaderBytes + length);
        return finish(*next == FrameStatus::kOk);
      }
    }
  }
  // Slow path: scan byte by byte for a frame that validates (cheap prefilter first).
  w.Consume(1);
  while (true) {
    const size_t avail = w.Ensure(kFrameHeaderBytes + 1);
    if (avail < kFrameHeaderBytes + 1) {
      w.Consume(avail);
      return finish(false);
    }
    const uint32_t length = LoadLe32(w.data());
    if (length >= kMinRecordBytes && length <= kMaxRecordBytes &&
        w.data()[kFrameHeaderBytes] == kRecordFirstByte) {
      auto st = CheckFrameAt(w, 0, scratch, n);
      if (st.ok() && *st == FrameStatus::kOk) return finish(true);
    }
    w.Consume(1);
  }
}

Result<bool> LogReader::Next(proto::LogRecord& record) {
  if (failed_) return *failed_;
  if (at_end_) return false;
  Window& w = *window_;
  while (true) {
    record_offset_ = w.offset();
    size_t n = 0;
    auto st = CheckFrameAt(w, 0, record, n);
    if (w.io_error()) {
      failed_ = std::make_unique<Error>(MakeError(
          ErrorCode::kIo,
          name_ + ": read error at byte offset " + std::to_string(w.offset() + w.available())));
      return *failed_;
    }
    if (st.ok() && *st == FrameStatus::kOk) {
      w.Consume(n);
      ++records_;
      return true;
    }
    if (st.ok() && *st == FrameStatus::kEnd) {
      at_end_ = true;
      sha256_ = w.FinishSha256();
      return false;
    }
    const bool incomplete = st.ok();  // kIncomplete: the frame runs past the end of the input
    Error why = incomplete ? MakeError(ErrorCode::kTruncated, "incomplete record at byte offset " +
                                                                  std::to_string(w.offset()))
                           : st.error();
    if (!incomplete && !options_.skip_corrupt) {
      failed_ = std::make_unique<Error>(
          MakeError(why.code, name_ + ": " + why.message + " (after " + std::to_string(records_) +
                                  " good records; --skip-corrupt resyncs past it)"));
      return *failed_;
    }
    if (incomplete && !options_.skip_corrupt) {
      truncated_offset_ = w.offset();
      truncated_bytes_ = w.available();
      w.Consume(w.available());
      continue;  // now at the end
    }
    Resync(why, record);
  }
}

std::string LogReader::sha256_hex() const { return sha256_; }

}  // namespace strata::ingest
