// The ensemble's turns (host/baton.hpp): one thread at a time, the member named, every turn.
#include <gtest/gtest.h>

#include <atomic>
#include <random>
#include <thread>
#include <vector>

#include "host/baton.hpp"

namespace silodem {
namespace {

// Members take turns in an order drawn at random; each records its own turns. A lost wakeup
// would hang, a wrong one would put a turn in another member's log, a turn not waited for
// would show as two threads inside at once.
TEST(Baton, EachTurnRunsTheMemberNamedAndNoOtherThread) {
  constexpr int kMembers = 24, kTurns = 4000;
  Baton baton(kMembers);
  std::atomic<int> inside{0};
  std::atomic<int> overlaps{0};
  std::vector<std::vector<int>> seen(kMembers);  // the turn numbers member k ran
  int turn_number = 0;                           // written by the coordinator between turns
  std::vector<int> wanted(kMembers, 0);          // turns each member is still to get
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
        if (inside.fetch_add(1) != 0) ++overlaps;
        if (left > 0) seen[k].push_back(turn_number);
        inside.fetch_sub(1);
        if (left > 0) baton.give_back(k);
      }
      baton.done(k);
    });
  std::vector<std::vector<int>> expected(kMembers);
  for (int t = 0; t < kTurns; ++t) {
    turn_number = t;
    baton.hand_to(order[t]);
    if (inside.load() != 0) ++overlaps;
    expected[order[t]].push_back(t);
  }
  // One more turn each, in which each member ends.
  for (int k = 0; k < kMembers; ++k) baton.hand_to(k);
  for (std::thread& th : threads) th.join();
  EXPECT_EQ(overlaps.load(), 0);
  for (int k = 0; k < kMembers; ++k) EXPECT_EQ(seen[k], expected[k]) << "member " << k;
}

}  // namespace
}  // namespace silodem
