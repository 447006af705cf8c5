/// @file response_cache.h
/// @brief Internal: one event loop's cache of whole serialized answers (http_server.cpp).
#pragma once

#include <list>
#include <memory>
#include <string>
#include <unordered_map>
#include <utility>

namespace strata::server {

/// Whole serialized answers (head and the body's shared bytes) to GETs of DEM and mesh
/// tiles, one cache per event loop: each loop runs on one thread, so no lock. Keyed by
/// the target, the gzip choice and the latest version (what an unpinned URL resolves to),
/// bounded by size, least recently used out first. Only 200s of open-read servers to
/// requests without If-None-Match are kept; anything else takes the handler.
class ResponseCache {
 public:
  struct Entry {
    std::shared_ptr<const std::string> head;
    std::shared_ptr<const std::string> body;
    std::string route;
  };
  explicit ResponseCache(size_t max_bytes) : max_bytes_(max_bytes) {}

  const Entry* Find(const std::string& key) {
    auto it = index_.find(key);
    if (it == index_.end()) return nullptr;
    order_.splice(order_.begin(), order_, it->second);
    return &it->second->second;
  }
  void Put(const std::string& key, Entry e) {
    const size_t cost = Cost(key, e);
    if (cost > max_bytes_ / 8 || index_.count(key)) return;
    order_.emplace_front(key, std::move(e));
    index_.emplace(key, order_.begin());
    bytes_ += cost;
    while (bytes_ > max_bytes_) {
      bytes_ -= Cost(order_.back().first, order_.back().second);
      index_.erase(order_.back().first);
      order_.pop_back();
    }
  }

 private:
  static size_t Cost(const std::string& key, const Entry& e) {
    // The body's bytes are shared with the tile service's cache; counted anyway, so that
    // the bound holds when that one evicts them.
    return key.size() * 2 + (e.head ? e.head->size() : 0) + (e.body ? e.body->size() : 0) + 128;
  }
  const size_t max_bytes_;
  size_t bytes_ = 0;
  std::list<std::pair<std::string, Entry>> order_;
  std::unordered_map<std::string, std::list<std::pair<std::string, Entry>>::iterator> index_;
};

}  // namespace strata::server
