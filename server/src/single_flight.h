/// @file single_flight.h
/// @brief Internal: one computation for every caller that asks for the same thing while
/// it runs (a flood of one diff or verification costs one, not one per pool thread).
#pragma once

#include <exception>
#include <functional>
#include <future>
#include <map>
#include <mutex>

namespace strata::server {

/// The value of `make` for a key, computed once for all the callers that ask while it is
/// being computed; a caller that asks after it finished computes it again (what to keep
/// is the caller's cache). Thread-safe.
template <class Key, class Value>
class SingleFlight {
 public:
  Value Get(const Key& key, const std::function<Value()>& make) {
    std::promise<Value> promise;
    {
      std::unique_lock lock(mu_);
      if (auto it = running_.find(key); it != running_.end()) {
        const std::shared_future<Value> running = it->second;
        lock.unlock();
        return running.get();
      }
      running_.emplace(key, promise.get_future().share());
    }
    try {
      Value v = make();
      Done(key);
      promise.set_value(v);
      return v;
    } catch (...) {
      Done(key);
      promise.set_exception(std::current_exception());
      throw;
    }
  }

 private:
  void Done(const Key& key) {
    std::lock_guard lock(mu_);
    running_.erase(key);
  }

  std::mutex mu_;
  std::map<Key, std::shared_future<Value>> running_;
};

}  // namespace strata::server
