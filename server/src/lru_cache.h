/// @file lru_cache.h
/// @brief Internal: a thread-safe least-recently-used cache of shared immutable values,
/// bounded by their total size in bytes.
#pragma once

#include <list>
#include <memory>
#include <mutex>
#include <string>
#include <unordered_map>

namespace strata::server {

class LruCache {
 public:
  explicit LruCache(size_t max_bytes) : max_bytes_(max_bytes) {}

  /// A cached string, or nullptr.
  std::shared_ptr<const std::string> Get(const std::string& key) {
    return std::static_pointer_cast<const std::string>(Find(key));
  }
  void Put(const std::string& key, std::shared_ptr<const std::string> value) {
    const size_t cost = value->size() + key.size() + 64;
    Insert(key, std::move(value), cost);
  }
  /// Any other value, with its size given by the caller. The caller uses one type per key.
  template <class T>
  std::shared_ptr<const T> GetObject(const std::string& key) {
    return std::static_pointer_cast<const T>(Find(key));
  }
  template <class T>
  void PutObject(const std::string& key, std::shared_ptr<const T> value, size_t cost) {
    Insert(key, std::move(value), cost + key.size() + 64);
  }
  size_t bytes() const {
    std::lock_guard lock(mu_);
    return bytes_;
  }

 private:
  struct Entry {
    std::string key;
    std::shared_ptr<const void> value;
    size_t cost;
  };

  std::shared_ptr<const void> Find(const std::string& key) {
    std::lock_guard lock(mu_);
    auto it = index_.find(key);
    if (it == index_.end()) return nullptr;
    order_.splice(order_.begin(), order_, it->second);  // most recent first
    return it->second->value;
  }

  void Insert(const std::string& key, std::shared_ptr<const void> value, size_t cost) {
    if (cost > max_bytes_) return;
    std::lock_guard lock(mu_);
    if (auto it = index_.find(key); it != index_.end()) {
      bytes_ -= it->second->cost;
      order_.erase(it->second);
      index_.erase(it);
    }
    order_.push_front({key, std::move(value), cost});
    index_[key] = order_.begin();
    bytes_ += cost;
    while (bytes_ > max_bytes_ && !order_.empty()) {
      bytes_ -= order_.back().cost;
      index_.erase(order_.back().key);
      order_.pop_back();
    }
  }

  const size_t max_bytes_;
  mutable std::mutex mu_;
  size_t bytes_ = 0;
  std::list<Entry> order_;
  std::unordered_map<std::string, std::list<Entry>::iterator> index_;
};

}  // namespace strata::server
