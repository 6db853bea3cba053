// The host backends' split of grains over threads (thread_ranges.hpp): the ranges always cover
// every grain once, in order; their ends move to where the measured times are equal; one pass
// disturbed by the machine moves them by a bounded step only.
#include <gtest/gtest.h>

#include <algorithm>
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

}  // namespace
}  // namespace silodem
