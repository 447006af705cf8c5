#include "subscribers.h"

namespace strata::server {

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

void SubscriberSet::Join(std::weak_ptr<Subscriber> s) {
  std::lock_guard lock(mu_);
  if (auto p = s.lock()) subs_[p.get()] = s;
  metrics_.SetWsClients(static_cast<int64_t>(subs_.size()));
}

void SubscriberSet::Leave(Subscriber* s) {
  std::lock_guard lock(mu_);
  subs_.erase(s);
  metrics_.SetWsClients(static_cast<int64_t>(subs_.size()));
}

std::vector<std::weak_ptr<Subscriber>> SubscriberSet::Snapshot() {
  std::vector<std::weak_ptr<Subscriber>> v;
  std::lock_guard lock(mu_);
  for (const auto& [p, w] : subs_) v.push_back(w);
  return v;
}

void SubscriberSet::Broadcast(std::shared_ptr<const std::string> message) {
  // Copy the weak pointers, send without the lock (chat-multi's shared_state::send).
  for (const auto& w : Snapshot())
    if (auto s = w.lock()) s->SendText(message);
}

void SubscriberSet::PollAndBroadcast(TileService& service) {
  std::lock_guard poll_lock(poll_mu_);  // the poller and the ingest thread
  auto fresh = service.Poll();
  if (!fresh || fresh->empty()) return;
  const std::vector<std::weak_ptr<Subscriber>> v = Snapshot();
  for (const auto& version : *fresh) {
    ChangedTiles changed;
    if (auto rows = service.Changes(version.id)) {
      for (const auto& r : *rows) changed[r.row.layer].push_back(r.row.id);
    }
    const auto push = std::make_shared<const VersionPush>(version.id, std::move(changed));
    for (const auto& w : v) {
      if (auto s = w.lock()) {
        s->SendVersion(push);
        metrics_.IncWsMessages("version");
      }
    }
    if (version.data_t1_s > 1e9)  // data times in Unix seconds: the lag is meaningful
      metrics_.SetIngestLag(version.commit_time_s - version.data_t1_s);
  }
}

void SubscriberSet::CloseAll() {
  for (const auto& w : Snapshot())
    if (auto s = w.lock()) s->Close();
}

}  // namespace strata::server
