#include "server_state.h"

#include <signal.h>
#include <unistd.h>

#include <cctype>
#include <cerrno>
#include <chrono>
#include <cstdlib>
#include <filesystem>
#include <nlohmann/json.hpp>

#include "strata/ingest/ingest_log.h"

namespace strata::server {
namespace {

/// Removes the uploads that a server process which is gone (killed during an upload or
/// its ingest) staged in STORE/incoming: "post-N-PID.slog" and "ws-N-PID.slog" whose PID
/// is not a live process. Those of live processes stay.
void RemoveStaleUploads(const std::string& store_dir) {
  std::error_code ec;
  for (const auto& e :
       std::filesystem::directory_iterator(std::filesystem::path(store_dir) / "incoming", ec)) {
    const std::string name = e.path().filename().string();
    const auto dash = name.rfind('-'), dot = name.rfind(".slog");
    if (dash == std::string::npos || dot == std::string::npos || dot < dash) continue;
    const pid_t pid = static_cast<pid_t>(std::atol(name.substr(dash + 1, dot - dash - 1).c_str()));
    if (pid <= 0 || pid == ::getpid() || ::kill(pid, 0) == 0 || errno == EPERM) continue;
    std::error_code rm;
    std::filesystem::remove(e.path(), rm);
  }
}

}  // namespace

Result<std::shared_ptr<SharedState>> SharedState::Make(const ServerOptions& options) {
  auto state = std::make_shared<SharedState>();
  state->options = options;
  auto service = TileService::Open(options.store_dir);
  if (!service) return service.error();
  RemoveStaleUploads(options.store_dir);
  state->service = std::move(*service);
  if (!options.auth_file.empty()) {
    auto auth = LoadAuth(options.auth_file);
    if (!auth) return auth.error();
    state->auth = std::move(*auth);
  }
  state->context.service = state->service.get();
  state->context.auth = &state->auth;
  state->context.tickets = &state->tickets;
  state->context.metrics = &state->metrics;
  state->context.web_dir = options.web_dir;
  state->context.public_url = options.public_url;
  state->ingest_thread_ = std::thread([s = state.get()] { s->IngestLoop(); });
  return state;
}

VersionPush::VersionPush(int64_t id, ChangedTiles changed)
    : id_(id),
      changed_(std::move(changed)),
      unfiltered_(std::make_shared<const std::string>(VersionMessage(id_, changed_, nullptr))) {}

std::shared_ptr<const std::string> VersionPush::MessageFor(const Subscription& s) const {
  const bool all_layers = s.layers.empty() || (s.WantsLayer("dem") && s.WantsLayer("mesh"));
  if (all_layers && s.min_zoom == 0 && s.max_zoom == kMaxZoom && s.west_deg <= -180 &&
      s.east_deg >= 180 && s.south_deg <= -kMaxMercatorLat_deg &&
      s.north_deg >= kMaxMercatorLat_deg)
    return unfiltered_;  // the common case
  // The filter as a key: layers, zooms and the bbox's exact bits.
  std::string key;
  for (const auto& l : s.layers) key += l + ',';
  key += std::to_string(s.min_zoom) + ',' + std::to_string(s.max_zoom);
  for (double d : {s.west_deg, s.south_deg, s.east_deg, s.north_deg}) {
    key += ',';
    key.append(reinterpret_cast<const char*>(&d), sizeof d);
  }
  std::lock_guard lock(mu_);
  auto& m = by_filter_[key];
  if (!m) m = std::make_shared<const std::string>(VersionMessage(id_, changed_, &s));
  return m;
}

SharedState::~SharedState() { DrainIngest(std::chrono::milliseconds(0)); }

void SharedState::Join(std::weak_ptr<Subscriber> s) {
  std::lock_guard lock(subs_mu_);
  if (auto p = s.lock()) subs_[p.get()] = s;
  metrics.SetWsClients(static_cast<int64_t>(subs_.size()));
}

void SharedState::Leave(Subscriber* s) {
  std::lock_guard lock(subs_mu_);
  subs_.erase(s);
  metrics.SetWsClients(static_cast<int64_t>(subs_.size()));
}

void SharedState::Broadcast(std::shared_ptr<const std::string> message) {
  // Copy the weak pointers, send without the lock (chat-multi's shared_state::send).
  std::vector<std::weak_ptr<Subscriber>> v;
  {
    std::lock_guard lock(subs_mu_);
    for (const auto& [p, w] : subs_) v.push_back(w);
  }
  for (const auto& w : v)
    if (auto s = w.lock()) s->SendText(message);
}

void SharedState::PollAndBroadcast() {
  std::lock_guard poll_lock(poll_mu_);  // the poller and the ingest thread
  auto fresh = service->Poll();
  if (!fresh || fresh->empty()) return;
  std::vector<std::weak_ptr<Subscriber>> v;
  {
    std::lock_guard lock(subs_mu_);
    for (const auto& [p, w] : subs_) v.push_back(w);
  }
  for (const auto& version : *fresh) {
    ChangedTiles changed;
    if (auto rows = service->Changes(version.id)) {
      for (const auto& r : *rows) changed[r.row.layer].push_back(r.row.id);
    }
    const auto push = std::make_shared<const VersionPush>(version.id, std::move(changed));
    for (const auto& w : v) {
      if (auto s = w.lock()) {
        s->SendVersion(push);
        metrics.IncWsMessages("version");
      }
    }
    if (version.data_t1_s > 1e9)  // data times in Unix seconds: the lag is meaningful
      metrics.SetIngestLag(version.commit_time_s - version.data_t1_s);
  }
}

void SharedState::CloseAll() {
  std::vector<std::weak_ptr<Subscriber>> v;
  {
    std::lock_guard lock(subs_mu_);
    for (const auto& [p, w] : subs_) v.push_back(w);
  }
  for (const auto& w : v)
    if (auto s = w.lock()) s->Close();
  std::vector<std::weak_ptr<Stoppable>> c;
  {
    std::lock_guard lock(conns_mu_);
    for (const auto& [p, w] : conns_) c.push_back(w);
  }
  for (const auto& w : c)
    if (auto s = w.lock()) s->StopIfIdle();
}

void SharedState::Track(Stoppable* c, std::weak_ptr<Stoppable> w) {
  std::lock_guard lock(conns_mu_);
  conns_[c] = std::move(w);
}

void SharedState::Untrack(Stoppable* c) {
  std::lock_guard lock(conns_mu_);
  conns_.erase(c);
}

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

void SharedState::SubmitIngest(const std::string& path, const std::string& name,
                               std::function<void(HttpResponse)> done) {
  std::lock_guard lock(ingest_mu_);
  if (ingest_stop_) {
    std::error_code ec;  // the writer thread would have removed it
    std::filesystem::remove(path, ec);
    done(ErrorResponse(503, "the server is shutting down", "/api/v1/ingest"));
    return;
  }
  ingest_queue_.push_back({path, name, std::move(done)});
  metrics.AddPendingIngests(1);
  ingest_cv_.notify_all();
}

void SharedState::IngestLoop() {
  while (true) {
    IngestJob job;
    {
      std::unique_lock lock(ingest_mu_);
      ingest_cv_.wait(lock, [&] { return ingest_stop_ || !ingest_queue_.empty(); });
      if (ingest_queue_.empty()) return;  // stopping, nothing left
      job = std::move(ingest_queue_.front());
      ingest_queue_.pop_front();
      ingest_busy_ = true;
    }
    ingest::IngestOptions o;
    o.log_path = job.path;
    o.log_name = job.name;
    o.store_dir = options.store_dir;
    auto r = ingest::IngestLog(o);
    std::error_code ec;
    std::filesystem::remove(job.path, ec);
    PollAndBroadcast();  // push the new versions now, not at the next poll
    HttpResponse res;
    if (!r) {
      // The log's own faults are the client's (422); a second writer is a conflict.
      Error e = r.error();
      std::error_code aec;
      const std::string store_abs = std::filesystem::absolute(options.store_dir, aec).string();
      e.message =
          Redacted(e.message, {{job.path, job.name},
                               {std::filesystem::absolute(job.path, aec).string(), job.name},
                               {store_abs, "the store"},
                               {options.store_dir, "the store"}});
      res = ErrorResponse(e, "/api/v1/ingest", ErrorSubject::kUploadedContent);
      metrics.IncIngest("error");
    } else {
      nlohmann::json j = {{"versions", r->versions},
                          {"already_ingested", r->already_ingested},
                          {"resumed", r->resumed},
                          {"localized", r->localized},
                          {"log_sha256", r->log_sha256},
                          {"scans", r->scans},
                          {"truncated_bytes", r->truncated_bytes}};
      res.status = r->already_ingested ? 200 : 201;
      res.route = "/api/v1/ingest";
      res.headers.emplace_back("Content-Type", "application/json");
      res.body = std::make_shared<const std::string>(j.dump());
      metrics.IncIngest("ok", r->scans);
    }
    job.done(std::move(res));
    metrics.AddPendingIngests(-1);
    std::lock_guard lock(ingest_mu_);
    ingest_busy_ = false;
    ingest_cv_.notify_all();
  }
}

void SharedState::DrainIngest(std::chrono::milliseconds timeout) {
  {
    std::unique_lock lock(ingest_mu_);
    ingest_cv_.wait_for(lock, timeout, [&] { return ingest_queue_.empty() && !ingest_busy_; });
    ingest_stop_ = true;
    ingest_cv_.notify_all();
  }
  if (ingest_thread_.joinable() && ingest_thread_.get_id() != std::this_thread::get_id())
    ingest_thread_.join();
}

}  // namespace strata::server
