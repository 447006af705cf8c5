/// @file log_edit.h
/// @brief Reading a log whole and writing it again, for tests that damage or reorder
/// its records.
#pragma once

#include <gtest/gtest.h>

#include <cstdint>
#include <filesystem>
#include <fstream>
#include <string>
#include <vector>

#include "strata/ingest/log_reader.h"
#include "strata/ingest/log_writer.h"

namespace strata::testing {

/// A log read whole, to be damaged or reordered and written again.
struct Log {
  strata::proto::LogHeader header;
  std::vector<strata::proto::LogRecord> records;
  std::vector<uint64_t> offsets;  ///< byte offset of each record's frame
};

/// Every record a log's reader gives, with its byte offset.
inline Log ReadLog(const std::string& path) {
  Log log;
  auto r = ingest::LogReader::Open(path);
  EXPECT_TRUE(r.ok());
  log.header = (*r)->header();
  strata::proto::LogRecord rec;
  while (true) {
    const uint64_t at = (*r)->offset();
    auto n = (*r)->Next(rec);
    if (!n.ok() || !*n) break;
    log.offsets.push_back(at);
    log.records.push_back(rec);
  }
  return log;
}

inline void WriteLog(const std::filesystem::path& path, const strata::proto::LogHeader& h,
                     const std::vector<strata::proto::LogRecord>& records) {
  auto w = ingest::LogWriter::Open(path.string(), h);
  ASSERT_TRUE(w.ok());
  for (const auto& r : records) ASSERT_TRUE((*w)->Write(r).ok());
  ASSERT_TRUE((*w)->Close().ok());
}

/// The indices of the multibeam pings among `log.records`.
inline std::vector<size_t> Pings(const Log& log) {
  std::vector<size_t> out;
  for (size_t i = 0; i < log.records.size(); ++i)
    if (log.records[i].has_multibeam()) out.push_back(i);
  return out;
}

/// The poses of the TUM trajectory `from` up to time `t_max_s` written to `to`, comments kept.
inline void WriteTumUntil(const std::filesystem::path& from, const std::filesystem::path& to,
                          double t_max_s) {
  std::ifstream in(from);
  std::ofstream out(to, std::ios::trunc);
  ASSERT_TRUE(in && out) << from << " -> " << to;
  for (std::string line; std::getline(in, line);) {
    if (!line.empty() && line[0] != '#' && std::stod(line) > t_max_s) break;
    out << line << "\n";
  }
  out.close();
  ASSERT_TRUE(out) << "cannot write " << to;
}

}  // namespace strata::testing
