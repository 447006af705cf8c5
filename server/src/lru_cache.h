/// @file lru_cache.h
/// @brief Internal: a thread-safe least-recently-used cache of shared immutable values,
/// bounded by their total size in bytes.
///
/// The size counted is what the entries take of the heap: the value's bytes, and for
/// every entry its list node, its index node and bucket, its key's characters (held
/// twice: in the node and in the index), the value's control block and the allocator's
/// header on each allocation (tests/server/lru_cache_test.cpp measures it against
/// glibc's own count). Counting only the value and the key let a cache of many small
/// entries (row look-ups of tiles outside the site) take 3.5 times its bound.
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
  /// `value` should come from std::make_shared (one allocation for it and its count).
  void Put(const std::string& key, std::shared_ptr<const std::string> value) {
    const size_t cost = kSharedString + HeapBytes(*value);
    Insert(key, std::move(value), cost);
  }
  /// Any other value, with its size given by the caller. The caller uses one type per key.
  template <class T>
  std::shared_ptr<const T> GetObject(const std::string& key) {
    return std::static_pointer_cast<const T>(Find(key));
  }
  template <class T>
  void PutObject(const std::string& key, std::shared_ptr<const T> value, size_t cost) {
    Insert(key, std::move(value), cost + kMallocHeader + 16 + sizeof(T));
  }
  size_t bytes() const {
    std::lock_guard lock(mu_);
    return bytes_;
  }
  size_t entries() const {
    std::lock_guard lock(mu_);
    return index_.size();
  }

 private:
  struct Entry {
    std::string key;
    std::shared_ptr<const void> value;
    size_t cost;
  };
  using Order = std::list<Entry>;
  using Index = std::unordered_map<std::string, Order::iterator>;

  /// glibc malloc's header and rounding on each allocation, on average (64-bit).
  static constexpr size_t kMallocHeader = 16;
  /// A std::string's characters on the heap (none while they fit its inline buffer).
  static size_t HeapBytes(const std::string& s) {
    return s.capacity() > 15 ? s.capacity() + 1 + kMallocHeader : 0;
  }
  /// A value string made by make_shared: its control block, the string, one header.
  static constexpr size_t kSharedString = 16 + sizeof(std::string) + kMallocHeader;
  /// What an entry costs besides its value: the list node (two links and the Entry), the
  /// index node (next link, cached hash, key, iterator), a bucket, the key's characters
  /// twice.
  static size_t EntryOverhead(const std::string& key) {
    return (2 * sizeof(void*) + sizeof(Entry) + kMallocHeader) +
           (2 * sizeof(void*) + sizeof(std::string) + sizeof(Order::iterator) + kMallocHeader) +
           sizeof(void*) + 2 * HeapBytes(key);
  }

  std::shared_ptr<const void> Find(const std::string& key) {
    std::lock_guard lock(mu_);
    auto it = index_.find(key);
    if (it == index_.end()) return nullptr;
    order_.splice(order_.begin(), order_, it->second);  // most recent first
    return it->second->value;
  }

  void Insert(const std::string& key, std::shared_ptr<const void> value, size_t cost) {
    cost += EntryOverhead(key);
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
  Order order_;
  Index index_;
};

}  // namespace strata::server
