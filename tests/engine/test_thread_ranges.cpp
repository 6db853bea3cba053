// The host backends' split of grains over threads (thread_ranges.hpp): the ranges always cover
// every grain once, in order; their ends move to where the measured times are equal; one pass
// disturbed by the machine moves them by a bounded step only; a thread that is done takes
// chunks from another's range, and every grain is still done exactly once.
#include <gtest/gtest.h>

#include <algorithm>
#include <chrono>
#include <numeric>
#include <vector>

#include "kernels/thread_ranges.hpp"

namespace silodem {
namespace {

// Cost of each range under a per-grain cost, as the timed loop would measure it.
void measure(ThreadRanges& r, int threads, const std::vector<double>& cost) {
  for (int t = 0; t < threads; ++t)
    r.seconds(t) = std::accumulate(cost.begin() + r.ends(t), cost.begin() + r.ends(t + 1), 0.0);
}

void expect_cover(const ThreadRanges& r, int threads, int grains) {
  EXPECT_EQ(r.ends(0), 0);
  EXPECT_EQ(r.ends(threads), grains);
  for (int t = 0; t < threads; ++t) EXPECT_LE(r.ends(t), r.ends(t + 1)) << "range " << t;
}

// Grains near one side cost four times the others (walls along it, say).
std::vector<double> lopsided(int grains) {
  std::vector<double> cost(grains, 1.0);
  for (int i = 0; i < grains / 3; ++i) cost[i] = 4.0;
  return cost;
}

TEST(ThreadRanges, StartsEvenAndBalancesMeasuredTime) {
  for (const int threads : {2, 3, 4}) {
    const int grains = 2500;
    const std::vector<double> cost = lopsided(grains);
    ThreadRanges r;
    r.prepare(threads, grains);
    for (int t = 0; t <= threads; ++t) EXPECT_EQ(r.ends(t), t * grains / threads);
    for (int pass = 0; pass < 200; ++pass) {
      measure(r, threads, cost);
      r.prepare(threads, grains);
      expect_cover(r, threads, grains);
    }
    measure(r, threads, cost);
    const double total = std::accumulate(cost.begin(), cost.end(), 0.0);
    // Equal shares to within a few grains of the dearest kind (4 units each).
    for (int t = 0; t < threads; ++t)
      EXPECT_NEAR(r.seconds(t), total / threads, 4.0 * 4) << threads << " threads, range " << t;
  }
}

TEST(ThreadRanges, OneDisturbedPassMovesTheEndsABoundedStep) {
  const int threads = 2, grains = 16000;
  std::vector<double> cost(grains, 1.0);
  ThreadRanges r;
  r.prepare(threads, grains);
  measure(r, threads, cost);
  r.seconds(1) *= 100;  // the second thread was preempted for this pass
  r.prepare(threads, grains);
  expect_cover(r, threads, grains);
  EXPECT_EQ(r.ends(1), grains / 2 + grains / (16 * threads));
  // Balanced again once the machine is quiet.
  for (int pass = 0; pass < 50; ++pass) {
    measure(r, threads, cost);
    r.prepare(threads, grains);
  }
  EXPECT_NEAR(r.ends(1), grains / 2, 2);
}

TEST(ThreadRanges, FollowsTheGrainCountAndTheThreadCount) {
  ThreadRanges r;
  r.prepare(2, 1000);
  std::vector<double> cost = lopsided(1000);
  for (int pass = 0; pass < 100; ++pass) {
    measure(r, 2, cost);
    r.prepare(2, 1000);
  }
  const int balanced = r.ends(1);
  EXPECT_LT(balanced, 500);  // the dear grains come first
  // Grains inserted: the split keeps its place in proportion, with nothing left out.
  r.prepare(2, 3000);
  expect_cover(r, 2, 3000);
  EXPECT_EQ(r.ends(1), balanced * 3);
  // Every grain removed, then some again.
  r.prepare(2, 0);
  expect_cover(r, 2, 0);
  r.prepare(2, 10);
  expect_cover(r, 2, 10);
  EXPECT_EQ(r.ends(1), 5);
  // Another thread count: an even split again.
  r.prepare(4, 10);
  expect_cover(r, 4, 10);
  EXPECT_EQ(r.ends(2), 5);
}

// Claims from the front and the back of one range, in any interleaving, never overlap and
// leave nothing out.
TEST(ThreadRanges, ClaimsFromBothEndsCoverARangeOnce) {
  ThreadRanges r;
  r.prepare(2, 1000);
  const int no_kernel = 0;  // claims alone: the kernel is never called
  const OverThreadRanges<int> over(no_kernel, r);
  std::vector<int> seen(1000, 0);
  int begin, end, claims = 0;
  for (bool front = true;; front = !front) {
    if (!over.claim(0, front, begin, end)) break;
    ASSERT_LT(begin, end);
    EXPECT_LE(end - begin, OverThreadRanges<int>::chunk);
    for (int i = begin; i < end; ++i) ++seen[i];
    ++claims;
  }
  for (int i = 0; i < 1000; ++i) EXPECT_EQ(seen[i], i < 500 ? 1 : 0) << "grain " << i;
  EXPECT_EQ(claims, (500 + OverThreadRanges<int>::chunk - 1) / OverThreadRanges<int>::chunk);
  EXPECT_FALSE(over.claim(0, false, begin, end));
  // The next pass starts from the whole range again.
  r.prepare(2, 1000);
  EXPECT_TRUE(over.claim(0, true, begin, end));
  EXPECT_EQ(begin, 0);
}

// Counts how often each grain is done; grains below slow_below are slow. Those of the first
// range also wait until another thread has taken from that range's back (or 10 s have
// passed), so that the taking does not depend on how the threads happen to be scheduled.
struct CountVisits {
  Kokkos::View<int*, Kokkos::HostSpace> visits;
  int slow_below;
  Kokkos::View<std::uint64_t* [8], Kokkos::HostSpace> unclaimed;
  int first_range_end;
  void operator()(const int i) const {
    Kokkos::atomic_inc(&visits(i));
    if (i < slow_below) {
      const auto give_up = std::chrono::steady_clock::now() + std::chrono::seconds(10);
      while (i < first_range_end &&
             ThreadRanges::back_of(Kokkos::atomic_load(&unclaimed(0, 0))) >= first_range_end &&
             std::chrono::steady_clock::now() < give_up) {
      }
      const auto until = std::chrono::steady_clock::now() + std::chrono::microseconds(50);
      while (std::chrono::steady_clock::now() < until) {
      }
    }
  }
};

// A range that costs far more than the others is partly done by the other threads, each grain
// exactly once, and the split still moves towards balance (the share the others took is
// counted as the owner's time).
TEST(ThreadRanges, IdleThreadsTakeFromAnotherRangeAndDoEachGrainOnce) {
  using Host = Kokkos::DefaultHostExecutionSpace;
  const int threads = Host().concurrency();
  if (threads < 2) GTEST_SKIP() << "one host thread: nothing to take from";
  const int grains = 1000 * threads;
  ThreadRanges r;
  r.prepare(threads, grains);
  const int before = r.ends(1);
  const Kokkos::View<int*, Kokkos::HostSpace> visits("visits", grains);
  for (int pass = 1; pass <= 3; ++pass) {
    const CountVisits count{visits, 1000, r.unclaimed, r.ends(1)};
    Kokkos::parallel_for("test::over_thread_ranges",
                         Kokkos::RangePolicy<Host>(Host(), 0, threads, Kokkos::ChunkSize(1)),
                         OverThreadRanges<CountVisits>(count, r));
    Host().fence();
    for (int i = 0; i < grains; ++i) ASSERT_EQ(count.visits(i), pass) << "grain " << i;
    int taken = 0;
    for (int t = 1; t < threads; ++t) taken += r.taken(t);
    // Thread 0 alone would need 50 ms for its range; the others finish theirs at once and
    // take from it (each of its grains waits for that).
    EXPECT_GT(taken, 0) << "pass " << pass;
    EXPECT_GT(r.seconds(0), 0);
    r.prepare(threads, grains);
    expect_cover(r, threads, grains);
  }
  EXPECT_LT(r.ends(1), before);
}

// A range the others took entirely says nothing of its cost: the split stays.
TEST(ThreadRanges, ARangeWithUnknownCostLeavesTheSplit) {
  ThreadRanges r;
  r.prepare(2, 1000);
  r.seconds(0) = -1;
  r.seconds(1) = 2.0;
  r.prepare(2, 1000);
  EXPECT_EQ(r.ends(1), 500);
}

}  // namespace
}  // namespace silodem
