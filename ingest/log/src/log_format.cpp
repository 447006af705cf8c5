#include "strata/ingest/log_format.h"

#include <google/protobuf/io/coded_stream.h>
#include <google/protobuf/io/zero_copy_stream_impl_lite.h>

#include <cmath>
#include <stdexcept>

#include "strata/ingest/crc32c.h"

namespace strata::ingest {

uint32_t LoadLe32(const uint8_t* p) {
  return uint32_t{p[0]} | (uint32_t{p[1]} << 8) | (uint32_t{p[2]} << 16) | (uint32_t{p[3]} << 24);
}

void StoreLe32(uint32_t v, uint8_t* p) {
  p[0] = static_cast<uint8_t>(v);
  p[1] = static_cast<uint8_t>(v >> 8);
  p[2] = static_cast<uint8_t>(v >> 16);
  p[3] = static_cast<uint8_t>(v >> 24);
}

void AppendFrame(const google::protobuf::MessageLite& message, std::string& out) {
  const size_t size = message.ByteSizeLong();
  if (size > kMaxRecordBytes) {
    throw std::length_error("log record of " + std::to_string(size) + " bytes exceeds the " +
                            std::to_string(kMaxRecordBytes) + "-byte frame limit");
  }
  const size_t start = out.size();
  out.resize(start + kFrameHeaderBytes + size);
  auto* frame = reinterpret_cast<uint8_t*>(out.data() + start);
  {
    google::protobuf::io::ArrayOutputStream array(frame + kFrameHeaderBytes,
                                                  static_cast<int>(size));
    google::protobuf::io::CodedOutputStream coded(&array);
    coded.SetSerializationDeterministic(true);
    message.SerializeWithCachedSizes(&coded);
  }
  StoreLe32(static_cast<uint32_t>(size), frame);
  StoreLe32(Crc32c(frame + kFrameHeaderBytes, size), frame + 4);
}

Result<void> ParseRecordPayload(const uint8_t* payload, size_t size, proto::LogRecord& record,
                                uint64_t offset) {
  if (!record.ParseFromArray(payload, static_cast<int>(size))) {
    return MakeError(ErrorCode::kCorrupt, "record at byte offset " + std::to_string(offset) +
                                              ": payload does not parse as a LogRecord");
  }
  if (!record.has_t()) {
    return MakeError(ErrorCode::kCorrupt, "record at byte offset " + std::to_string(offset) +
                                              ": no timestamp (field t)");
  }
  if (!std::isfinite(record.t())) {
    return MakeError(ErrorCode::kCorrupt, "record at byte offset " + std::to_string(offset) +
                                              ": timestamp (field t) is not a finite number");
  }
  return {};
}

Result<void> DecodeFrame(const uint8_t* data, size_t size, google::protobuf::MessageLite& message,
                         uint64_t base_offset) {
  const std::string at = " at byte offset " + std::to_string(base_offset);
  if (size < kFrameHeaderBytes) {
    return MakeError(ErrorCode::kTruncated, "frame" + at + " has " + std::to_string(size) +
                                                " bytes, fewer than its 8-byte prefix");
  }
  const uint32_t length = LoadLe32(data);
  const uint32_t crc = LoadLe32(data + 4);
  if (length > kMaxRecordBytes) {
    return MakeError(ErrorCode::kCorrupt, "frame" + at + ": length " + std::to_string(length) +
                                              " exceeds the limit of " +
                                              std::to_string(kMaxRecordBytes));
  }
  if (size < kFrameHeaderBytes + length) {
    return MakeError(ErrorCode::kTruncated,
                     "frame" + at + ": length " + std::to_string(length) + " but only " +
                         std::to_string(size - kFrameHeaderBytes) + " payload bytes");
  }
  if (size > kFrameHeaderBytes + length) {
    return MakeError(ErrorCode::kCorrupt, "frame" + at + ": " +
                                              std::to_string(size - kFrameHeaderBytes - length) +
                                              " bytes after the payload");
  }
  const uint32_t actual = Crc32c(data + kFrameHeaderBytes, length);
  if (actual != crc) {
    char buf[64];
    std::snprintf(buf, sizeof buf, " (stored 0x%08x, computed 0x%08x)", crc, actual);
    return MakeError(ErrorCode::kCorrupt, "bad CRC" + at + buf);
  }
  if (auto* record = dynamic_cast<proto::LogRecord*>(&message)) {
    return ParseRecordPayload(data + kFrameHeaderBytes, length, *record, base_offset);
  }
  if (!message.ParseFromArray(data + kFrameHeaderBytes, static_cast<int>(length))) {
    return MakeError(ErrorCode::kCorrupt,
                     "frame" + at + ": payload does not parse as " + message.GetTypeName());
  }
  return {};
}

std::string_view PayloadName(proto::LogRecord::PayloadCase c) {
  using R = proto::LogRecord;
  switch (c) {
    case R::kImu:
      return "imu";
    case R::kDvl:
      return "dvl";
    case R::kUsbl:
      return "usbl";
    case R::kPressure:
      return "pressure";
    case R::kGnss:
      return "gnss";
    case R::kSoundSpeed:
      return "sound_speed";
    case R::kSoundSpeedProfile:
      return "sound_speed_profile";
    case R::kMultibeam:
      return "multibeam";
    case R::kRangeScan:
      return "range_scan";
    case R::kPose:
      return "pose";
    case R::kAnnotation:
      return "annotation";
    case R::PAYLOAD_NOT_SET:
      return "none";
  }
  return "unknown";
}

std::string_view PayloadName(const proto::LogRecord& record) {
  return PayloadName(record.payload_case());
}

}  // namespace strata::ingest
