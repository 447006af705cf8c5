/// @file ingest_writer.h
/// @brief Internal: the server's one ingest writer, a thread that runs the staged logs
/// of POST /api/v1/ingest and WS /ingest through `ingest::IngestLog` one at a time (the
/// store has one writer). No Beast in it.
#pragma once

#include <chrono>
#include <condition_variable>
#include <deque>
#include <functional>
#include <mutex>
#include <string>
#include <thread>

#include "strata/server/handler.h"
#include "strata/server/http_server.h"
#include "strata/server/metrics.h"

namespace strata::server {

/// A queue of staged logs and the thread that ingests them, in order. Submit and Drain
/// may be called from any thread.
class IngestWriter {
 public:
  /// `options` (its store_dir) and `metrics` are read by the writer thread and must
  /// outlive the writer; `after_ingest` runs on it after each ingest, before the answer
  /// (to push the new versions at once, not at the next poll).
  IngestWriter(const ServerOptions& options, Metrics& metrics, std::function<void()> after_ingest);
  /// Stops the writer without waiting for queued ingests (Drain with no time).
  ~IngestWriter();
  IngestWriter(const IngestWriter&) = delete;
  IngestWriter& operator=(const IngestWriter&) = delete;

  /// Starts the writer thread (once).
  void Start();
  /// Queues the staged log at `path` for the writer thread; `done` gets the response
  /// (versions created, or the error) from that thread. The file is removed afterwards.
  /// `name` is the log's name as the uploader gave it: its versions' provenance, and in
  /// error messages in place of the staging path (which, like the store's path and the
  /// process id, a client is never told). Once stopping, `done` gets a 503 at once.
  void Submit(const std::string& path, const std::string& name,
              std::function<void(HttpResponse)> done);
  /// Waits up to `timeout` for queued ingests to finish, then stops the writer: what is
  /// still queued is ingested before the thread ends, and joined here (unless called on
  /// the writer thread itself).
  void Drain(std::chrono::milliseconds timeout);

 private:
  struct Job {
    std::string path, name;
    std::function<void(HttpResponse)> done;
  };
  void Loop();
  /// Ingests one job: the log into the store, the staged file removed, the answer made.
  HttpResponse Run(const Job& job);

  const ServerOptions& options_;
  Metrics& metrics_;
  const std::function<void()> after_ingest_;
  std::mutex mu_;
  std::condition_variable cv_;
  std::deque<Job> queue_;
  bool busy_ = false, stop_ = false;
  std::thread thread_;
};

}  // namespace strata::server
