#include "ingest_writer.h"

#include <cctype>
#include <filesystem>
#include <initializer_list>
#include <nlohmann/json.hpp>
#include <utility>

#include "strata/ingest/ingest_log.h"

namespace strata::server {
namespace {

/// Whether `c` can continue a path (so that a match of a shorter path inside a longer one,
/// or of "store" inside a word, is not one).
bool PathChar(char c) {
  return std::isalnum(static_cast<unsigned char>(c)) || c == '_' || c == '-' || c == '.';
}

/// `text` with every occurrence of each pair's first string, as a whole path (not inside
/// a longer name), replaced by its second.
std::string Redacted(std::string text,
                     std::initializer_list<std::pair<std::string, std::string>> pairs) {
  for (const auto& [from, to] : pairs) {
    if (from.empty()) continue;
    for (size_t at = text.find(from); at != std::string::npos;) {
      const size_t end = at + from.size();
      const bool whole = (at == 0 || !PathChar(text[at - 1]) || text[at - 1] == '.') &&
                         (end == text.size() || !PathChar(text[end]) || text[end] == '.');
      if (whole) {
        text.replace(at, from.size(), to);
        at = text.find(from, at + to.size());
      } else {
        at = text.find(from, at + 1);
      }
    }
  }
  return text;
}

}  // namespace

IngestWriter::IngestWriter(const ServerOptions& options, Metrics& metrics,
                           std::function<void()> after_ingest)
    : options_(options), metrics_(metrics), after_ingest_(std::move(after_ingest)) {}

IngestWriter::~IngestWriter() { Drain(std::chrono::milliseconds(0)); }

void IngestWriter::Start() {
  thread_ = std::thread([this] { Loop(); });
}

void IngestWriter::Submit(const std::string& path, const std::string& name,
                          std::function<void(HttpResponse)> done) {
  std::lock_guard lock(mu_);
  if (stop_) {
    std::error_code ec;  // the writer thread would have removed it
    std::filesystem::remove(path, ec);
    done(ErrorResponse(503, "the server is shutting down", "/api/v1/ingest"));
    return;
  }
  queue_.push_back({path, name, std::move(done)});
  metrics_.AddPendingIngests(1);
  cv_.notify_all();
}

void IngestWriter::Loop() {
  while (true) {
    Job job;
    {
      std::unique_lock lock(mu_);
      cv_.wait(lock, [&] { return stop_ || !queue_.empty(); });
      if (queue_.empty()) return;  // stopping, nothing left
      job = std::move(queue_.front());
      queue_.pop_front();
      busy_ = true;
    }
    job.done(Run(job));
    metrics_.AddPendingIngests(-1);
    std::lock_guard lock(mu_);
    busy_ = false;
    cv_.notify_all();
  }
}

HttpResponse IngestWriter::Run(const Job& job) {
  ingest::IngestOptions o;
  o.log_path = job.path;
  o.log_name = job.name;
  o.store_dir = options_.store_dir;
  auto r = ingest::IngestLog(o);
  std::error_code ec;
  std::filesystem::remove(job.path, ec);
  after_ingest_();  // push the new versions now, not at the next poll
  HttpResponse res;
  if (!r) {
    // The log's own faults are the client's (422); a second writer is a conflict.
    Error e = r.error();
    std::error_code aec;
    const std::string store_abs = std::filesystem::absolute(options_.store_dir, aec).string();
    e.message = Redacted(e.message, {{job.path, job.name},
                                     {std::filesystem::absolute(job.path, aec).string(), job.name},
                                     {store_abs, "the store"},
                                     {options_.store_dir, "the store"}});
    res = ErrorResponse(e, "/api/v1/ingest", ErrorSubject::kUploadedContent);
    metrics_.IncIngest("error");
  } else {
    nlohmann::json j = {{"versions", r->versions},
                        {"already_ingested", r->already_ingested},
                        {"resumed", r->resumed},
                        {"localized", r->localized},
                        {"log_sha256", r->log_sha256},
                        {"scans", r->scans},
                        {"scans_already_in_store", r->already_in_store},
                        {"truncated_bytes", r->truncated_bytes}};
    res.status = r->already_ingested || r->versions.empty() ? 200 : 201;  // 201: versions made
    res.route = "/api/v1/ingest";
    res.headers.emplace_back("Content-Type", "application/json");
    res.body = std::make_shared<const std::string>(j.dump());
    metrics_.IncIngest("ok", r->scans);
  }
  return res;
}

void IngestWriter::Drain(std::chrono::milliseconds timeout) {
  {
    std::unique_lock lock(mu_);
    cv_.wait_for(lock, timeout, [&] { return queue_.empty() && !busy_; });
    stop_ = true;
    cv_.notify_all();
  }
  if (thread_.joinable() && thread_.get_id() != std::this_thread::get_id()) thread_.join();
}

}  // namespace strata::server
