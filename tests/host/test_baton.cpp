// The ensemble's turns (host/baton.hpp): one thread at a time, the member named, every turn.
#include <gtest/gtest.h>

#include <atomic>
#include <chrono>
#include <cstdio>
#include <cstdlib>
#include <future>
#include <random>
#include <thread>
#include <vector>

#include "host/baton.hpp"

namespace silodem {
namespace {

// Whoever holds the turn (the coordinator between turns, or a member in its turn) enters
// this section; two inside at once is a turn run beside another.
void hold_turn(std::atomic<int>& inside, std::atomic<int>& overlaps) {
  if (inside.fetch_add(1) != 0) ++overlaps;
  for (int i = 0; i < 20; ++i) std::this_thread::yield();  // long enough to be overlapped
  inside.fetch_sub(1);
}

// Members take turns in an order drawn at random; each records the turns it ran. A wrong or
// lost wakeup leaves someone waiting for ever: the watchdog below turns that into a failure.
// A turn run beside another shows as an overlap, a turn run by the wrong member in the logs.
TEST(Baton, EachTurnRunsTheMemberNamedAndNoOtherThread) {
  constexpr int kMembers = 24, kTurns = 4000;
  std::promise<void> finished;
  std::thread watchdog([f = finished.get_future()]() mutable {
    if (f.wait_for(std::chrono::seconds(60)) == std::future_status::timeout) {
      std::fprintf(stderr, "Baton test: no progress in 60 s: a turn was lost or misdelivered\n");
      std::abort();  // the hung threads cannot be joined
    }
  });
  Baton baton(kMembers);
  std::atomic<int> inside{0}, overlaps{0};
  std::atomic<int> turn_number{-1};              // set by the coordinator before each turn
  std::vector<std::vector<int>> seen(kMembers);  // the turn numbers member k ran
  std::vector<int> wanted(kMembers, 0);          // turns each member is to get
  std::mt19937 rng(12345);
  std::vector<int> order;
  for (int t = 0; t < kTurns; ++t) {
    const int k = static_cast<int>(rng() % kMembers);
    order.push_back(k);
    ++wanted[k];
  }
  std::vector<std::thread> threads;
  for (int k = 0; k < kMembers; ++k)
    threads.emplace_back([&, k] {
      baton.wait_for(k);
      for (int left = wanted[k]; left >= 0; --left) {
        hold_turn(inside, overlaps);
        if (left > 0) seen[k].push_back(turn_number.load());
        if (left > 0) baton.give_back(k);
      }
      baton.done(k);
    });
  std::vector<std::vector<int>> expected(kMembers);
  for (int t = 0; t < kTurns; ++t) {
    hold_turn(inside, overlaps);
    turn_number = t;
    baton.hand_to(order[t]);
    expected[order[t]].push_back(t);
  }
  // One more turn each, in which each member ends.
  for (int k = 0; k < kMembers; ++k) {
    hold_turn(inside, overlaps);
    baton.hand_to(k);
  }
  for (std::thread& th : threads) th.join();
  finished.set_value();
  watchdog.join();
  EXPECT_EQ(overlaps.load(), 0);
  for (int k = 0; k < kMembers; ++k) EXPECT_EQ(seen[k], expected[k]) << "member " << k;
}

}  // namespace
}  // namespace silodem
