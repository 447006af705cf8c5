// Vehicle log format: round trip, truncation, corruption, resync, garbage.
#include <google/protobuf/util/message_differencer.h>
#include <gtest/gtest.h>
#include <openssl/sha.h>
#include <unistd.h>

#include <cstdio>
#include <filesystem>
#include <fstream>
#include <random>
#include <set>

#include "strata/ingest/log_reader.h"
#include "strata/ingest/log_sample.h"
#include "strata/ingest/log_summary.h"
#include "strata/ingest/log_writer.h"

namespace strata::ingest {
namespace {

using google::protobuf::util::MessageDifferencer;

std::vector<proto::LogRecord> Sample(double seconds) {
  std::vector<proto::LogRecord> out;
  ForEachSampleRecord(seconds, [&](const proto::LogRecord& r) { out.push_back(r); });
  return out;
}

/// Byte offset of the end of each record's frame in EncodeLog(header, records).
std::vector<size_t> FrameEnds(const proto::LogHeader& header,
                              const std::vector<proto::LogRecord>& records) {
  std::vector<size_t> ends;
  size_t off = EncodeLog(header, {}).size();
  for (const auto& r : records) {
    off += kFrameHeaderBytes + r.ByteSizeLong();
    ends.push_back(off);
  }
  return ends;
}

std::vector<proto::LogRecord> ReadAll(LogReader& reader, std::optional<Error>* error = nullptr) {
  std::vector<proto::LogRecord> out;
  proto::LogRecord r;
  while (true) {
    auto next = reader.Next(r);
    if (!next) {
      if (error) *error = next.error();
      break;
    }
    if (!*next) break;
    out.push_back(r);
  }
  return out;
}

std::string TempPath(const std::string& name) {
  return (std::filesystem::temp_directory_path() /
          (name + "-" + std::to_string(::getpid()) + ".slog"))
      .string();
}

TEST(Log, RoundTripEveryRecordTypeThroughAFile) {
  const auto header = SampleHeader();
  const auto records = Sample(10.0);
  std::set<int> types;
  for (const auto& r : records) types.insert(r.payload_case());
  // Every payload type of the schema is present.
  const auto* oneof = proto::LogRecord::descriptor()->FindOneofByName("payload");
  ASSERT_EQ(types.size(), static_cast<size_t>(oneof->field_count()));

  const std::string path = TempPath("roundtrip");
  {
    auto writer = LogWriter::Open(path, header);
    ASSERT_TRUE(writer.ok()) << writer.error().message;
    for (const auto& r : records) ASSERT_TRUE((*writer)->Write(r).ok());
    ASSERT_TRUE((*writer)->Close().ok());
  }
  // The file is byte-identical to the in-memory encoding (determinism).
  std::ifstream in(path, std::ios::binary);
  const std::string bytes((std::istreambuf_iterator<char>(in)), {});
  EXPECT_EQ(bytes, EncodeLog(header, records));

  auto reader = LogReader::Open(path);
  ASSERT_TRUE(reader.ok()) << reader.error().message;
  proto::LogHeader expected_header = header;
  expected_header.set_format_version(kLogFormatVersion);
  EXPECT_TRUE(MessageDifferencer::Equals((*reader)->header(), expected_header));
  std::optional<Error> error;
  const auto back = ReadAll(**reader, &error);
  EXPECT_FALSE(error);
  ASSERT_EQ(back.size(), records.size());
  for (size_t i = 0; i < records.size(); ++i) {
    ASSERT_TRUE(MessageDifferencer::Equals(back[i], records[i])) << "record " << i;
  }
  EXPECT_EQ((*reader)->truncated_bytes(), 0u);
  std::filesystem::remove(path);
}

TEST(Log, SummaryCountsAndRates) {
  const auto records = Sample(10.0);
  auto reader = LogReader::FromBytes(EncodeLog(SampleHeader(), records));
  ASSERT_TRUE(reader.ok());
  const auto s = Summarize(**reader);
  EXPECT_EQ(s.records, records.size());
  EXPECT_EQ(s.by_type.at("imu").count, 2001u);  // 200 Hz over [0, 10] s inclusive
  EXPECT_NEAR(s.by_type.at("imu").RateHz(), 200.0, 1e-9);
  EXPECT_EQ(s.by_type.at("multibeam").count, 101u);
  EXPECT_NEAR(s.by_source.at("mbes").RateHz(), 10.0, 1e-9);
  EXPECT_NEAR(*s.last_t_s - *s.first_t_s, 10.0, 1e-6);
  EXPECT_EQ(s.backwards_in_source, 0u);
  EXPECT_FALSE(s.error);
}

TEST(Log, TruncatedAtEveryByteKeepsAllCompleteRecords) {
  const auto header = SampleHeader();
  const auto records = Sample(0.05);
  const std::string bytes = EncodeLog(header, records);
  const auto ends = FrameEnds(header, records);
  const size_t first_record = EncodeLog(header, {}).size();
  for (size_t cut = 0; cut <= bytes.size(); ++cut) {
    auto reader = LogReader::FromBytes(bytes.substr(0, cut));
    if (cut < first_record) {
      ASSERT_FALSE(reader.ok()) << cut;
      EXPECT_EQ(reader.error().code, ErrorCode::kTruncated) << cut;
      continue;
    }
    ASSERT_TRUE(reader.ok()) << cut << ": " << reader.error().message;
    std::optional<Error> error;
    const auto back = ReadAll(**reader, &error);
    ASSERT_FALSE(error) << cut << ": " << error->message;
    const size_t complete = std::upper_bound(ends.begin(), ends.end(), cut) - ends.begin();
    ASSERT_EQ(back.size(), complete) << cut;
    const size_t last_end = complete ? ends[complete - 1] : first_record;
    EXPECT_EQ((*reader)->truncated_bytes(), cut - last_end) << cut;
  }
}

struct Corrupted {
  std::string bytes;
  size_t record;  // index of the damaged record
  size_t offset;  // its frame offset
};

Corrupted FlipByteInRecord(size_t record, size_t byte_in_frame) {
  const auto header = SampleHeader();
  const auto records = Sample(0.2);
  std::string bytes = EncodeLog(header, records);
  const auto ends = FrameEnds(header, records);
  const size_t offset = record == 0 ? EncodeLog(header, {}).size() : ends[record - 1];
  bytes[offset + byte_in_frame] ^= 0x20;
  return {bytes, record, offset};
}

TEST(Log, FlippedPayloadByteIsReportedAtItsOffset) {
  const auto c = FlipByteInRecord(17, 12);
  auto reader = LogReader::FromBytes(c.bytes);
  ASSERT_TRUE(reader.ok());
  std::optional<Error> error;
  const auto back = ReadAll(**reader, &error);
  EXPECT_EQ(back.size(), 17u);  // everything before it is kept
  ASSERT_TRUE(error);
  EXPECT_EQ(error->code, ErrorCode::kCorrupt);
  EXPECT_NE(error->message.find("bad CRC at byte offset " + std::to_string(c.offset)),
            std::string::npos)
      << error->message;
  // The reader stays stopped.
  proto::LogRecord r;
  EXPECT_FALSE((*reader)->Next(r).ok());
}

TEST(Log, FlippedLengthByteIsReportedAtItsOffset) {
  const auto c = FlipByteInRecord(5, 3);  // top byte of the length: 0x20 << 24, over the limit
  auto reader = LogReader::FromBytes(c.bytes);
  ASSERT_TRUE(reader.ok());
  std::optional<Error> error;
  EXPECT_EQ(ReadAll(**reader, &error).size(), 5u);
  ASSERT_TRUE(error);
  EXPECT_NE(error->message.find("byte offset " + std::to_string(c.offset)), std::string::npos)
      << error->message;
}

TEST(Log, SkipCorruptRecoversTheRecordsAfterIt) {
  const auto records = Sample(0.2);
  for (size_t byte : {3, 4, 12, 40}) {  // length, CRC, payload bytes
    const auto c = FlipByteInRecord(17, byte);
    auto reader = LogReader::FromBytes(c.bytes, {.skip_corrupt = true});
    ASSERT_TRUE(reader.ok());
    std::optional<Error> error;
    const auto back = ReadAll(**reader, &error);
    ASSERT_FALSE(error) << error->message;
    ASSERT_EQ(back.size(), records.size() - 1) << byte;
    for (size_t i = 0; i < back.size(); ++i) {
      ASSERT_TRUE(MessageDifferencer::Equals(back[i], records[i < 17 ? i : i + 1])) << i;
    }
    ASSERT_EQ((*reader)->skipped().size(), 1u);
    EXPECT_EQ((*reader)->skipped()[0].offset, c.offset);
    EXPECT_EQ((*reader)->skipped()[0].bytes, kFrameHeaderBytes + records[17].ByteSizeLong());
  }
}

TEST(Log, SkipCorruptResyncsPastInsertedGarbage) {
  const auto header = SampleHeader();
  const auto records = Sample(0.2);
  std::string bytes = EncodeLog(header, records);
  const size_t at = FrameEnds(header, records)[9];
  std::mt19937 rng(7);
  std::string garbage(1000, '\0');
  for (auto& ch : garbage) ch = static_cast<char>(rng());
  bytes.insert(at, garbage);
  auto reader = LogReader::FromBytes(bytes, {.skip_corrupt = true});
  ASSERT_TRUE(reader.ok());
  std::optional<Error> error;
  EXPECT_EQ(ReadAll(**reader, &error).size(), records.size());
  EXPECT_FALSE(error);
  ASSERT_EQ((*reader)->skipped().size(), 1u);
  EXPECT_EQ((*reader)->skipped()[0].offset, at);
  EXPECT_EQ((*reader)->skipped()[0].bytes, garbage.size());
}

TEST(Log, BadMagicAndFutureVersionAreClearErrors) {
  std::string bytes = EncodeLog(SampleHeader(), {});
  std::string text = "t,x,y,z\n1,2,3,4\n";
  auto r1 = LogReader::FromBytes(text);
  ASSERT_FALSE(r1.ok());
  EXPECT_EQ(r1.error().code, ErrorCode::kCorrupt);
  EXPECT_NE(r1.error().message.find("magic"), std::string::npos);
  bytes[8] = 9;  // format version 9
  auto r2 = LogReader::FromBytes(bytes);
  ASSERT_FALSE(r2.ok());
  EXPECT_EQ(r2.error().code, ErrorCode::kUnsupported);
}

TEST(Log, RandomGarbageNeverCrashes) {
  const std::string valid = EncodeLog(SampleHeader(), Sample(0.1));
  const std::string preamble = EncodeLog(SampleHeader(), {});
  std::mt19937 rng(42);
  for (int trial = 0; trial < 300; ++trial) {
    std::string bytes;
    switch (trial % 3) {
      case 0:  // pure garbage
        bytes.resize(rng() % 5000);
        for (auto& ch : bytes) ch = static_cast<char>(rng());
        break;
      case 1:  // valid header, garbage records
        bytes = preamble;
        for (int i = rng() % 5000; i > 0; --i) bytes += static_cast<char>(rng());
        break;
      default:  // a valid log with random byte mutations
        bytes = valid;
        for (int i = 1 + rng() % 20; i > 0; --i)
          bytes[rng() % bytes.size()] = static_cast<char>(rng());
    }
    for (bool skip : {false, true}) {
      auto reader = LogReader::FromBytes(bytes, {.skip_corrupt = skip});
      if (!reader.ok()) continue;
      std::optional<Error> error;
      ReadAll(**reader, &error);
      if (skip) {
        EXPECT_FALSE(error) << "trial " << trial;
      }
      EXPECT_LE((*reader)->offset(), bytes.size());
    }
  }
}

TEST(Log, LiveFramesDecodeOneByOne) {
  const auto records = Sample(0.02);
  for (const auto& r : records) {
    std::string frame;
    AppendFrame(r, frame);
    proto::LogRecord back;
    ASSERT_TRUE(
        DecodeFrame(reinterpret_cast<const uint8_t*>(frame.data()), frame.size(), back).ok());
    EXPECT_TRUE(MessageDifferencer::Equals(back, r));
    auto shorter =
        DecodeFrame(reinterpret_cast<const uint8_t*>(frame.data()), frame.size() - 1, back);
    ASSERT_FALSE(shorter.ok());
    EXPECT_EQ(shorter.error().code, ErrorCode::kTruncated);
    frame += "x";
    EXPECT_EQ(DecodeFrame(reinterpret_cast<const uint8_t*>(frame.data()), frame.size(), back)
                  .error()
                  .code,
              ErrorCode::kCorrupt);
  }
}

TEST(Log, WriterRefusesRecordsWithoutTimestamp) {
  const std::string path = TempPath("no-t");
  auto writer = LogWriter::Open(path, SampleHeader());
  ASSERT_TRUE(writer.ok());
  proto::LogRecord r;
  r.mutable_annotation()->set_text("no time");
  auto w = (*writer)->Write(r);
  ASSERT_FALSE(w.ok());
  EXPECT_EQ(w.error().code, ErrorCode::kInvalidArgument);
  std::filesystem::remove(path);
}

TEST(Log, Sha256OfTheWholeFile) {
  const std::string bytes = EncodeLog(SampleHeader(), Sample(0.3));
  auto reader = LogReader::FromBytes(bytes, {.compute_sha256 = true, .chunk_bytes = 4096});
  ASSERT_TRUE(reader.ok()) << reader.error().message;
  ReadAll(**reader);
  unsigned char md[SHA256_DIGEST_LENGTH];
  SHA256(reinterpret_cast<const unsigned char*>(bytes.data()), bytes.size(), md);
  std::string hex;
  char buf[3];
  for (unsigned char b : md) {
    std::snprintf(buf, sizeof buf, "%02x", b);
    hex += buf;
  }
  EXPECT_EQ((*reader)->sha256_hex(), hex);
}

}  // namespace
}  // namespace strata::ingest
