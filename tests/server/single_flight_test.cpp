// SingleFlight (server/src/single_flight.h): callers that ask for the same key while it is
// being computed share one computation (a flood of one diff or verification costs one).
#include "single_flight.h"

#include <gtest/gtest.h>

#include <atomic>
#include <condition_variable>
#include <mutex>
#include <stdexcept>
#include <thread>
#include <vector>

namespace strata::server {
namespace {

TEST(SingleFlight, CallersAskingMeanwhileShareOneComputation) {
  SingleFlight<int, int> flight;
  std::atomic<int> calls{0}, asked{0};
  std::mutex mu;
  std::condition_variable cv;
  bool release = false;
  std::vector<std::thread> threads;
  std::vector<int> got(8, 0);
  for (int i = 0; i < 8; ++i) {
    threads.emplace_back([&, i] {
      ++asked;
      got[i] = flight.Get(7, [&] {
        ++calls;
        std::unique_lock lock(mu);
        cv.wait(lock, [&] { return release; });  // until every caller has asked
        return 42;
      });
    });
  }
  while (asked < 8) std::this_thread::yield();
  std::this_thread::sleep_for(std::chrono::milliseconds(50));  // the 7 others are waiting
  {
    std::lock_guard lock(mu);
    release = true;
  }
  cv.notify_all();
  for (auto& t : threads) t.join();
  EXPECT_EQ(calls.load(), 1);
  for (int v : got) EXPECT_EQ(v, 42);
  // Asked again once it is done: computed again (keeping answers is the caller's cache).
  EXPECT_EQ(flight.Get(7, [&] { return ++calls, 43; }), 43);
  EXPECT_EQ(calls.load(), 2);
  // Another key is another computation; a throwing one reaches its caller and is forgotten.
  EXPECT_THROW(flight.Get(8, []() -> int { throw std::runtime_error("no"); }), std::runtime_error);
  EXPECT_EQ(flight.Get(8, [] { return 5; }), 5);
}

}  // namespace
}  // namespace strata::server
