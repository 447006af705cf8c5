// strata log info | cat | sample
#include <google/protobuf/util/json_util.h>

#include <cmath>
#include <cstdio>
#include <filesystem>
#include <iostream>
#include <memory>
#include <nlohmann/json.hpp>

#include "commands.h"
#include "progress.h"
#include "strata/ingest/log_reader.h"
#include "strata/ingest/log_sample.h"
#include "strata/ingest/log_summary.h"
#include "strata/ingest/log_writer.h"

namespace strata::apps {
namespace {

using nlohmann::json;

uint64_t FileSize(const std::string& path) {
  std::error_code ec;
  const auto size = std::filesystem::file_size(path, ec);
  return ec ? 0 : size;
}

json StatsJson(const ingest::RecordStats& s) {
  return {{"count", s.count},
          {"bytes", s.bytes},
          {"first_t", s.first_t_s},
          {"last_t", s.last_t_s},
          {"rate_hz", s.RateHz()}};
}

json SummaryJson(const ingest::LogSummary& s) {
  json j;
  j["format_version"] = s.format_version;
  j["bytes"] = s.file_bytes;
  j["records"] = s.records;
  j["vehicle_id"] = s.header.vehicle_id();
  j["vehicle_type"] = s.header.vehicle_type();
  j["site"] = {{"name", s.header.site().name()},
               {"origin",
                {s.header.site().origin().lat_deg(), s.header.site().origin().lon_deg(),
                 s.header.site().origin().height_m()}},
               {"projected_crs", s.header.site().projected_crs()}};
  if (s.first_t_s) {
    j["time"] = {
        {"first", *s.first_t_s}, {"last", *s.last_t_s}, {"span_s", *s.last_t_s - *s.first_t_s}};
  }
  for (const auto& [k, v] : s.by_type) j["types"][k] = StatsJson(v);
  for (const auto& [k, v] : s.by_source) {
    j["sources"][k] = StatsJson(v);
    j["sources"][k]["type"] = s.source_type.at(k);
  }
  json problems = json::object();
  problems["non_finite_times"] = s.non_finite_times;
  problems["backwards_in_source"] = s.backwards_in_source;
  problems["empty_payloads"] = s.empty_payloads;
  problems["truncated_bytes"] = s.truncated_bytes;
  if (s.truncated_bytes) problems["truncated_offset"] = s.truncated_offset;
  problems["skipped"] = json::array();
  for (const auto& r : s.skipped) {
    problems["skipped"].push_back({{"offset", r.offset}, {"bytes", r.bytes}, {"reason", r.reason}});
  }
  if (s.error) problems["error"] = s.error->message;
  j["problems"] = problems;
  if (!s.sha256.empty()) j["sha256"] = s.sha256;
  return j;
}

void PrintStatsTable(const char* title, const std::map<std::string, ingest::RecordStats>& m,
                     const std::map<std::string, std::string>* types) {
  std::printf("%s:\n", title);
  for (const auto& [name, st] : m) {
    std::printf("  %-20s %10llu records %12llu bytes %9.2f Hz", name.c_str(),
                static_cast<unsigned long long>(st.count),
                static_cast<unsigned long long>(st.bytes), st.RateHz());
    if (types) std::printf("  (%s)", types->at(name).c_str());
    std::printf("\n");
  }
}

void PrintSummary(const ingest::LogSummary& s, const std::string& path) {
  std::printf("log:        %s\n", path.c_str());
  std::printf("format:     version %u, %llu bytes, %llu records\n", s.format_version,
              static_cast<unsigned long long>(s.file_bytes),
              static_cast<unsigned long long>(s.records));
  if (!s.sha256.empty()) std::printf("sha256:     %s\n", s.sha256.c_str());
  std::printf("vehicle:    %s (%s)\n", s.header.vehicle_id().c_str(),
              s.header.vehicle_type().c_str());
  const auto& site = s.header.site();
  std::printf("site:       %s, origin %.7f %.7f %.2f m, %s\n", site.name().c_str(),
              site.origin().lat_deg(), site.origin().lon_deg(), site.origin().height_m(),
              site.projected_crs().c_str());
  if (s.first_t_s) {
    std::printf("time:       %.3f .. %.3f (%.3f s)\n", *s.first_t_s, *s.last_t_s,
                *s.last_t_s - *s.first_t_s);
  }
  PrintStatsTable("types", s.by_type, nullptr);
  PrintStatsTable("sources", s.by_source, &s.source_type);
  std::printf("problems:\n");
  int n = 0;
  auto problem = [&](const std::string& text) {
    std::printf("  %s\n", text.c_str());
    ++n;
  };
  if (s.non_finite_times) problem(std::to_string(s.non_finite_times) + " non-finite timestamps");
  if (s.backwards_in_source)
    problem(std::to_string(s.backwards_in_source) + " timestamps going backwards within a source");
  if (s.empty_payloads) problem(std::to_string(s.empty_payloads) + " records without payload");
  if (s.truncated_bytes)
    problem("truncated tail: " + std::to_string(s.truncated_bytes) + " bytes at offset " +
            std::to_string(s.truncated_offset) + " dropped");
  for (const auto& r : s.skipped)
    problem("skipped " + std::to_string(r.bytes) + " bytes at offset " + std::to_string(r.offset) +
            ": " + r.reason);
  if (s.error) problem("stopped: " + s.error->message);
  if (n == 0) std::printf("  none\n");
}

void Info(const std::string& path, bool skip_corrupt, bool as_json, bool sha) {
  ingest::LogReaderOptions options;
  options.skip_corrupt = skip_corrupt;
  options.compute_sha256 = sha;
  auto reader = Unwrap(ingest::LogReader::Open(path, options));
  ingest::LogSummary summary;
  {
    Progress progress("reading " + path, FileSize(path));
    summary = ingest::Summarize(*reader, [&](uint64_t off) { progress.Update(off); });
  }
  if (as_json) {
    std::printf("%s\n", SummaryJson(summary).dump(2).c_str());
  } else {
    PrintSummary(summary, path);
  }
  if (summary.error) throw DataError(summary.error->message);
}

void Cat(const std::string& path, bool skip_corrupt, bool with_header) {
  ingest::LogReaderOptions options;
  options.skip_corrupt = skip_corrupt;
  auto reader = Unwrap(ingest::LogReader::Open(path, options));
  google::protobuf::util::JsonPrintOptions json_options;
  json_options.preserve_proto_field_names = true;
  std::string line;
  if (with_header) {
    line.clear();
    (void)google::protobuf::util::MessageToJsonString(reader->header(), &line, json_options);
    std::printf("{\"header\":%s}\n", line.c_str());
  }
  proto::LogRecord record;
  while (true) {
    auto next = reader->Next(record);
    if (!next) throw DataError(next.error().message);
    if (!*next) break;
    line.clear();
    auto status = google::protobuf::util::MessageToJsonString(record, &line, json_options);
    if (!status.ok()) {
      throw DataError("record at byte offset " + std::to_string(reader->record_offset()) +
                      ": cannot print as JSON: " + status.ToString());
    }
    std::fwrite(line.data(), 1, line.size(), stdout);
    std::fputc('\n', stdout);
  }
  if (reader->truncated_bytes()) {
    std::fprintf(stderr, "strata: warning: truncated tail: %llu bytes at offset %llu dropped\n",
                 static_cast<unsigned long long>(reader->truncated_bytes()),
                 static_cast<unsigned long long>(reader->truncated_offset()));
  }
  for (const auto& r : reader->skipped()) {
    std::fprintf(stderr, "strata: warning: skipped %llu bytes at offset %llu: %s\n",
                 static_cast<unsigned long long>(r.bytes),
                 static_cast<unsigned long long>(r.offset), r.reason.c_str());
  }
}

void Sample(const std::string& out, double seconds) {
  auto writer = Unwrap(ingest::LogWriter::Open(out, ingest::SampleHeader()));
  Progress progress("writing " + out, 0);
  std::optional<Error> failed;
  ingest::ForEachSampleRecord(seconds, [&](const proto::LogRecord& r) {
    if (failed) return;
    if (auto w = writer->Write(r); !w) failed = w.error();
    progress.Update(writer->bytes_written());
  });
  if (failed) throw DataError(failed->message);
  Unwrap(writer->Close());
  std::fprintf(stderr, "wrote %s: %llu records, %llu bytes\n", out.c_str(),
               static_cast<unsigned long long>(writer->records_written()),
               static_cast<unsigned long long>(writer->bytes_written()));
}

}  // namespace

void RegisterLogCommands(CLI::App& app) {
  auto* log = app.add_subcommand("log", "Inspect and write vehicle logs (.slog)");
  log->require_subcommand(1);

  struct Opts {
    std::string path, out;
    bool skip_corrupt = false, json = false, sha = false, header = false;
    double seconds = 60;
  };
  auto opts = std::make_shared<Opts>();

  auto* info =
      log->add_subcommand("info", "Records per type and source, time span, rates, problems");
  info->add_option("FILE", opts->path, "vehicle log")->required();
  info->add_flag("--skip-corrupt", opts->skip_corrupt,
                 "resync past corrupt records and report them");
  info->add_flag("--json", opts->json, "print the summary as JSON");
  info->add_flag("--sha256", opts->sha, "also hash the file (SHA-256)");
  info->callback([opts] { Info(opts->path, opts->skip_corrupt, opts->json, opts->sha); });

  auto* cat = log->add_subcommand("cat", "Print every record as one JSON object per line");
  cat->add_option("FILE", opts->path, "vehicle log")->required();
  cat->add_flag("--skip-corrupt", opts->skip_corrupt,
                "resync past corrupt records (warns on stderr)");
  cat->add_flag("--header", opts->header, "print the log header first, as {\"header\": ...}");
  cat->callback([opts] { Cat(opts->path, opts->skip_corrupt, opts->header); });

  auto* sample = log->add_subcommand(
      "sample",
      "Write a log with synthetic records of every type (format sample, not a simulation)");
  sample->add_option("--out,-o", opts->out, "output log")->required();
  sample->add_option("--seconds", opts->seconds, "duration to generate")
      ->check(CLI::Range(0.0, 1e6))
      ->capture_default_str();
  sample->callback([opts] { Sample(opts->out, opts->seconds); });
}

}  // namespace strata::apps
