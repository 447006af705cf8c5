/// @file log_format.h
/// @brief The vehicle log framing (DESIGN.md section 4), shared by files and the live stream.
///
/// File: kMagic (8 bytes) | u32 LE format version | frame(LogHeader) | frame(LogRecord)...
/// Frame: [u32 LE payload length][u32 LE CRC-32C of the payload][payload].
/// Over `WS /ingest` each binary message is one frame, the first holding the LogHeader.
#pragma once

#include <cstddef>
#include <cstdint>
#include <string>
#include <string_view>

#include "strata/log.pb.h"
#include "strata/result.h"

namespace google::protobuf {
class MessageLite;
}

namespace strata::ingest {

/// File magic: non-ASCII first byte and CR LF / ^Z / LF to catch text-mode mangling (as PNG).
inline constexpr std::string_view kLogMagic{"\x89SLG\r\n\x1a\n", 8};
/// Format version written by this software; readers accept 1..kLogFormatVersion.
inline constexpr uint32_t kLogFormatVersion = 1;
/// Bytes before the first frame: magic + version.
inline constexpr size_t kLogPreambleBytes = kLogMagic.size() + 4;
/// Bytes of a frame's length + CRC prefix.
inline constexpr size_t kFrameHeaderBytes = 8;
/// Largest payload a frame may carry (a 512 x 4096 acoustic image is 2 MiB).
inline constexpr uint32_t kMaxRecordBytes = 16u << 20;

/// Appends frame(message) to `out`. Serialization is deterministic (map fields sorted),
/// so the same records give the same bytes.
/// @throw std::length_error if the message exceeds kMaxRecordBytes (a writer bug).
void AppendFrame(const google::protobuf::MessageLite& message, std::string& out);

/// Little-endian u32 at `p`.
uint32_t LoadLe32(const uint8_t* p);
/// Writes `v` little-endian into 4 bytes at `p`.
void StoreLe32(uint32_t v, uint8_t* p);

/// Checks a frame's framing and CRC and parses its payload into `message`.
/// `data`/`size` must be exactly one frame (as in one WS message).
/// Errors: kTruncated (frame shorter than its length), kCorrupt (length over the
/// limit or inconsistent, CRC mismatch, payload does not parse), with messages
/// that name the byte offset relative to `base_offset`.
Result<void> DecodeFrame(const uint8_t* data, size_t size, google::protobuf::MessageLite& message,
                         uint64_t base_offset = 0);

/// Parses a LogRecord payload (already CRC-checked) and checks the record's invariants
/// (a timestamp is present). `offset` is for the message only.
Result<void> ParseRecordPayload(const uint8_t* payload, size_t size, proto::LogRecord& record,
                                uint64_t offset);

/// Name of the record's payload type ("imu", "multibeam", ..., "none").
std::string_view PayloadName(const proto::LogRecord& record);
/// Name of a payload case number.
std::string_view PayloadName(proto::LogRecord::PayloadCase c);

}  // namespace strata::ingest
