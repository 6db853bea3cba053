// Host backends: one contiguous range of grains per thread, with ends that follow the measured
// time of each range. An even split of the grains leaves a thread waiting whenever the two
// halves differ in cost (walls along one side, a denser part of the pile); a dynamic schedule
// interleaves the ranges and pays for it in cache lines shared between threads (measured:
// twice as slow). Balanced on average, the threads still wait for each other at every pass's
// end, because a pass's time jitters on a shared machine: a thread that is done takes what
// is left of another's range from its far end, chunk by chunk, away from where the owner
// works. A grain's result does not depend on which thread computes it, so the trajectory is
// the same bitwise whatever the split.
#pragma once

#include <Kokkos_Core.hpp>
#include <algorithm>
#include <chrono>
#include <cstdint>
#include <vector>

#include "types.hpp"

namespace silodem {

struct ThreadRanges {
  // ends[t] .. ends[t+1] is thread t's range; seconds[t] what it took the last time, as
  // though thread t had done all of it (negative: unknown, the others took all of it).
  Kokkos::View<int*, Kokkos::HostSpace> ends;
  Kokkos::View<double*, Kokkos::HostSpace> seconds;
  // During a pass, what is still unclaimed of range t: its front in the low and its back in
  // the high 32 bits, so that the owner (from the front) and a thread that has run out (from
  // the back) claim with one compare-and-swap and never the same grain. One cache line each.
  Kokkos::View<std::uint64_t* [8], Kokkos::HostSpace> unclaimed;
  // Grains thread t took from other ranges in the last pass.
  Kokkos::View<int*, Kokkos::HostSpace> taken;
  int count = -1;

  // Even split on first use or when the thread count changes; rescaled when grains come or
  // go; otherwise the ends move part of the way to where the last measured times, spread
  // evenly within each range, would put equal shares.
  void prepare(int threads, int grains) {
    if (static_cast<int>(seconds.extent(0)) != threads) {
      ends = Kokkos::View<int*, Kokkos::HostSpace>("silodem::thread_range_ends", threads + 1);
      seconds = Kokkos::View<double*, Kokkos::HostSpace>("silodem::thread_range_seconds", threads);
      unclaimed = Kokkos::View<std::uint64_t* [8], Kokkos::HostSpace>(
          "silodem::thread_range_unclaimed", threads);
      taken = Kokkos::View<int*, Kokkos::HostSpace>("silodem::thread_range_taken", threads);
      count = -1;
    }
    if (grains != count) {
      for (int t = 0; t <= threads; ++t)
        ends(t) = count > 0 ? static_cast<int>(static_cast<long long>(ends(t)) * grains / count)
                            : static_cast<int>(static_cast<long long>(t) * grains / threads);
      ends(threads) = grains;
      for (int t = 0; t < threads; ++t) seconds(t) = 0;
      count = grains;
    } else {
      rebalance(threads);
    }
    for (int t = 0; t < threads; ++t) unclaimed(t, 0) = pack(ends(t), ends(t + 1));
  }

  static std::uint64_t pack(int front, int back) {
    return static_cast<std::uint32_t>(front) |
           (static_cast<std::uint64_t>(static_cast<std::uint32_t>(back)) << 32);
  }
  static int front_of(std::uint64_t u) { return static_cast<int>(u & 0xffffffffu); }
  static int back_of(std::uint64_t u) { return static_cast<int>(u >> 32); }

 private:
  std::vector<int> target_;  // workspace of rebalance, kept so that a pass allocates nothing

  void rebalance(int threads) {
    double total = 0;
    for (int t = 0; t < threads; ++t) {
      if (seconds(t) < 0) return;
      total += seconds(t);
    }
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

// f(i) for every grain: thread t works through range t from its front, timing it, then
// takes chunks of the other ranges from their backs. Host only. It holds the kernel by
// address, because a launch copies its functor several times and each copy of a View counts
// a reference with two atomic operations: a pass's kernel holds a few dozen Views. The kernel
// must outlive the launch (the caller fences before it goes).
template <class F>
struct OverThreadRanges {
  // Claims of a few microseconds: the compare-and-swap costs nothing beside them, and what a
  // thread is left waiting for at the end is at most one of them.
  static constexpr int chunk = 32;

  const F* f;
  Kokkos::View<const int*, Kokkos::HostSpace> ends;  // of the ThreadRanges
  Kokkos::View<double*, Kokkos::HostSpace> seconds;
  Kokkos::View<std::uint64_t* [8], Kokkos::HostSpace> unclaimed;
  Kokkos::View<int*, Kokkos::HostSpace> taken;

  OverThreadRanges(const F& f_, const ThreadRanges& r)
      : f(&f_), ends(r.ends), seconds(r.seconds), unclaimed(r.unclaimed), taken(r.taken) {}

  // The next chunk of range t, from its front or its back; false once none is left.
  bool claim(const int t, const bool from_front, int& begin, int& end) const {
    std::uint64_t* const u = &unclaimed(t, 0);
    std::uint64_t seen = Kokkos::atomic_load(u);
    for (;;) {
      const int front = ThreadRanges::front_of(seen), back = ThreadRanges::back_of(seen);
      if (front >= back) return false;
      begin = from_front ? front : std::max(front, back - chunk);
      end = from_front ? std::min(back, front + chunk) : back;
      const std::uint64_t next =
          from_front ? ThreadRanges::pack(end, back) : ThreadRanges::pack(front, begin);
      const std::uint64_t was = Kokkos::atomic_compare_exchange(u, seen, next);
      if (was == seen) return true;
      seen = was;
    }
  }

  template <class... Value>
  void run(const int t, Value&... v) const {
    // Every chunk left of `range` from one end; how many grains that was.
    const auto work_through = [&](const int range, const bool from_front) {
      int begin, end, done = 0;
      while (claim(range, from_front, begin, end)) {
        for (int i = begin; i < end; ++i) (*f)(i, v...);
        done += end - begin;
      }
      return done;
    };
    const auto start = std::chrono::steady_clock::now();
    const int own = work_through(t, true);
    const double s =
        std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
    const int n = ends(t + 1) - ends(t);
    // The part the others took would have cost as much per grain as the part this thread did.
    seconds(t) = own == n ? s : (own > 0 ? s * n / own : -1.0);
    const int threads = static_cast<int>(ends.extent(0)) - 1;
    int took = 0;
    for (int k = 1; k < threads; ++k) took += work_through((t + k) % threads, false);
    taken(t) = took;
  }
  void operator()(const int t) const { run(t); }
};

// The same for a reduction over grains (GatherKickDrift).
template <class F>
struct OverThreadRangesReduce {
  using value_type = typename F::value_type;
  OverThreadRanges<F> over;
  OverThreadRangesReduce(const F& f, const ThreadRanges& r) : over(f, r) {}
  void init(value_type& v) const { over.f->init(v); }
  void join(value_type& v, const value_type& o) const { over.f->join(v, o); }
  void final(value_type& v) const { over.f->final(v); }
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
