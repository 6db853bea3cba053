// Host backends: one contiguous range of grains per thread, with ends that follow the measured
// time of each range. An even split of the grains leaves a thread waiting whenever the two
// halves differ in cost (walls along one side, a denser part of the pile); a dynamic schedule
// interleaves the ranges and pays for it in cache lines shared between threads (measured:
// twice as slow). A grain's result does not depend on which thread computes it, so the
// trajectory is the same bitwise whatever the split.
#pragma once

#include <Kokkos_Core.hpp>
#include <algorithm>
#include <chrono>
#include <vector>

#include "types.hpp"

namespace silodem {

struct ThreadRanges {
  // ends[t] .. ends[t+1] is thread t's range; seconds[t] what it took the last time.
  Kokkos::View<int*, Kokkos::HostSpace> ends;
  Kokkos::View<double*, Kokkos::HostSpace> seconds;
  int count = -1;

  // Even split on first use or when the thread count changes; rescaled when grains come or
  // go; otherwise the ends move part of the way to where the last measured times, spread
  // evenly within each range, would put equal shares.
  void prepare(int threads, int grains) {
    if (static_cast<int>(seconds.extent(0)) != threads) {
      ends = Kokkos::View<int*, Kokkos::HostSpace>("silodem::thread_range_ends", threads + 1);
      seconds = Kokkos::View<double*, Kokkos::HostSpace>("silodem::thread_range_seconds", threads);
      count = -1;
    }
    if (grains != count) {
      for (int t = 0; t <= threads; ++t)
        ends(t) = count > 0 ? static_cast<int>(static_cast<long long>(ends(t)) * grains / count)
                            : static_cast<int>(static_cast<long long>(t) * grains / threads);
      ends(threads) = grains;
      for (int t = 0; t < threads; ++t) seconds(t) = 0;
      count = grains;
      return;
    }
    rebalance(threads);
  }

 private:
  std::vector<int> target_;  // workspace of rebalance, kept so that a pass allocates nothing

  void rebalance(int threads) {
    double total = 0;
    for (int t = 0; t < threads; ++t) total += seconds(t);
    if (!(total > 0)) return;
    std::vector<int>& target = target_;
    target.resize(threads + 1);
    target[0] = 0;
    target[threads] = count;
    // Walk the cumulative cost, linear within each range, to each multiple of total/threads.
    int t = 0;
    double before = 0;  // cost of the ranges before t
    for (int k = 1; k < threads; ++k) {
      const double want = total * k / threads;
      while (t < threads - 1 && before + seconds(t) < want) before += seconds(t++);
      const int n = ends(t + 1) - ends(t);
      const double share = seconds(t) > 0 ? (want - before) / seconds(t) : 0.5;
      target[k] = ends(t) + static_cast<int>(std::clamp(share, 0.0, 1.0) * n);
    }
    // Halfway, and no more than 1/16 of a range per pass: one pass slowed by the machine
    // (an interrupt, a neighbour on the host) must not throw the split far off.
    const int max_move = std::max(1, count / (16 * threads));
    for (int k = 1; k < threads; ++k) {
      const int move = std::clamp((target[k] - ends(k)) / 2, -max_move, max_move);
      ends(k) = std::clamp(ends(k) + move, ends(k - 1), count);
    }
    for (int k = threads - 1; k >= 1; --k) ends(k) = std::min(ends(k), ends(k + 1));
  }
};

// f(i) for every grain, thread t taking the range of ThreadRanges t and timing it. Host only.
template <class F>
struct OverThreadRanges {
  F f;
  Kokkos::View<const int*, Kokkos::HostSpace> ends;  // of the ThreadRanges
  Kokkos::View<double*, Kokkos::HostSpace> seconds;

  OverThreadRanges(const F& f_, const ThreadRanges& r) : f(f_), ends(r.ends), seconds(r.seconds) {}

  template <class... Value>
  void run(const int t, Value&... v) const {
    const auto start = std::chrono::steady_clock::now();
    for (int i = ends(t); i < ends(t + 1); ++i) f(i, v...);
    seconds(t) = std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
  }
  void operator()(const int t) const { run(t); }
};

// The same for a reduction over grains (GatherKickDrift).
template <class F>
struct OverThreadRangesReduce {
  using value_type = typename F::value_type;
  OverThreadRanges<F> over;
  OverThreadRangesReduce(const F& f, const ThreadRanges& r) : over(f, r) {}
  void init(value_type& v) const { over.f.init(v); }
  void join(value_type& v, const value_type& o) const { over.f.join(v, o); }
  void final(value_type& v) const { over.f.final(v); }
  void operator()(const int t, value_type& v) const { over.run(t, v); }
};

// One work item per thread, in order: with a static schedule, thread t gets item t. Call it
// before copying the ranges into a functor (it may allocate them).
inline Kokkos::RangePolicy<ExecSpace> thread_range_policy(const ExecSpace& exec,
                                                          ThreadRanges& ranges, int grains) {
  const int threads = exec.concurrency();
  ranges.prepare(threads, grains);
  return Kokkos::RangePolicy<ExecSpace>(exec, 0, threads, Kokkos::ChunkSize(1));
}

}  // namespace silodem
