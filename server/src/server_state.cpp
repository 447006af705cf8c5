#include "server_state.h"

#include <signal.h>
#include <unistd.h>

#include <cerrno>
#include <chrono>
#include <cstdlib>
#include <filesystem>
#include <vector>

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
  state->writer.Start();
  return state;
}

// The writer first, as before anything else goes: its thread uses the rest.
SharedState::~SharedState() { writer.Drain(std::chrono::milliseconds(0)); }

void SharedState::CloseAll() {
  subscribers.CloseAll();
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

}  // namespace strata::server
