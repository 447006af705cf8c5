#include "strata/ingest/log_summary.h"

#include <cmath>

namespace strata::ingest {

double RecordStats::RateHz() const {
  const double span = last_t_s - first_t_s;
  return count >= 2 && span > 0 ? static_cast<double>(count - 1) / span : 0.0;
}

namespace {

void Add(RecordStats& s, double t, uint64_t bytes) {
  if (std::isfinite(t)) {
    if (s.count == 0 || t < s.first_t_s) s.first_t_s = t;
    if (s.count == 0 || t > s.last_t_s) s.last_t_s = t;
  }
  ++s.count;
  s.bytes += bytes;
}

}  // namespace

LogSummary Summarize(LogReader& reader, const std::function<void(uint64_t)>& progress) {
  LogSummary s;
  s.header = reader.header();
  s.format_version = reader.format_version();
  std::map<std::string, double> last_t_by_source;
  proto::LogRecord record;
  while (true) {
    auto next = reader.Next(record);
    if (!next) {
      s.error = next.error();
      break;
    }
    if (!*next) break;
    const uint64_t bytes = reader.offset() - reader.record_offset();
    const double t = record.t();
    const std::string type(PayloadName(record));
    ++s.records;
    Add(s.by_type[type], t, bytes);
    Add(s.by_source[record.source()], t, bytes);
    s.source_type.emplace(record.source(), type);
    if (record.payload_case() == proto::LogRecord::PAYLOAD_NOT_SET) ++s.empty_payloads;
    if (!std::isfinite(t)) {
      ++s.non_finite_times;
    } else {
      if (!s.first_t_s || t < *s.first_t_s) s.first_t_s = t;
      if (!s.last_t_s || t > *s.last_t_s) s.last_t_s = t;
      auto [it, fresh] = last_t_by_source.emplace(record.source(), t);
      if (!fresh) {
        if (t < it->second) ++s.backwards_in_source;
        it->second = t;
      }
    }
    if (progress && (s.records & 1023) == 0) progress(reader.offset());
  }
  s.file_bytes = reader.offset();
  s.truncated_bytes = reader.truncated_bytes();
  s.truncated_offset = reader.truncated_offset();
  s.skipped = reader.skipped();
  s.sha256 = reader.sha256_hex();
  return s;
}

}  // namespace strata::ingest
