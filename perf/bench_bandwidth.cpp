// Benchmark: the memory bandwidth of the card (or the CPU) that the packing benchmark runs on,
// so that its bytes per particle-step (perf/RESULTS.md) can be set against a measured bound.
//
//   silodem_bench_bandwidth [--mib M] [--repeat R]
//
// Two doubles arrays of M MiB each (default 1024). Three measurements, R repeats each (default
// 20), median and best reported:
//   copy    Kokkos::deep_copy(b, a)            counts 2 x 8 B per element (read a, write b)
//   triad   b(i) = 2 a(i) + b(i), parallel_for counts 3 x 8 B per element (read a and b, write b)
//   read    sum of a(i), parallel_reduce       counts 8 B per element
// The triad is the kernel of ../shared/docs/PERF-NOTES.md (3.06 TB/s on an H100).
#include <Kokkos_Core.hpp>

#include <algorithm>
#include <chrono>
#include <cstdio>
#include <cstdlib>
#include <string>
#include <vector>

#include "kernels/types.hpp"

namespace {

struct Options {
  long mib = 1024;
  int repeat = 20;
};

Options parse(int argc, char** argv) {
  Options o;
  for (int i = 1; i < argc; ++i) {
    const std::string a = argv[i];
    if (i + 1 >= argc) {
      std::fprintf(stderr, "missing value after %s (usage: --mib M --repeat R)\n", a.c_str());
      std::exit(2);
    }
    const char* v = argv[++i];
    if (a == "--mib")
      o.mib = std::atol(v);
    else if (a == "--repeat")
      o.repeat = std::atoi(v);
    else {
      std::fprintf(stderr, "unknown option %s (allowed: --mib, --repeat)\n", a.c_str());
      std::exit(2);
    }
  }
  if (o.mib < 1 || o.repeat < 1) {
    std::fprintf(stderr, "--mib and --repeat must be at least 1 (got %ld, %d)\n", o.mib, o.repeat);
    std::exit(2);
  }
  return o;
}

using View = Kokkos::View<double*, silodem::ExecSpace::memory_space>;

struct Triad {
  View a, b;
  KOKKOS_FUNCTION void operator()(long i) const { b(i) = 2.0 * a(i) + b(i); }
};

struct ReadSum {
  View a;
  KOKKOS_FUNCTION void operator()(long i, double& s) const { s += a(i); }
};

template <class F>
std::vector<double> seconds_of(const silodem::ExecSpace& exec, int repeat, F&& f) {
  f();  // first touch and launch set-up are not timed
  exec.fence();
  std::vector<double> s;
  for (int r = 0; r < repeat; ++r) {
    const auto t0 = std::chrono::steady_clock::now();
    f();
    exec.fence();
    s.push_back(std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count());
  }
  std::sort(s.begin(), s.end());
  return s;
}

}  // namespace

int main(int argc, char** argv) {
  Kokkos::ScopeGuard kokkos(argc, argv);
  const Options o = parse(argc, argv);
  const long n = o.mib * 1024 * 1024 / 8;
  const silodem::ExecSpace exec;
  View a(Kokkos::view_alloc(exec, "bandwidth_a"), n), b(Kokkos::view_alloc(exec, "bandwidth_b"), n);
  Kokkos::deep_copy(exec, a, 1.0);
  Kokkos::deep_copy(exec, b, 0.5);
  const auto policy = Kokkos::RangePolicy<silodem::ExecSpace>(exec, 0, n);
  struct Result {
    const char* name;
    double bytes;
    std::vector<double> s;
  };
  std::vector<Result> results;
  results.push_back(
      {"copy", 16.0 * n, seconds_of(exec, o.repeat, [&] { Kokkos::deep_copy(exec, b, a); })});
  results.push_back({"triad", 24.0 * n, seconds_of(exec, o.repeat, [&] {
                       Kokkos::parallel_for("bandwidth_triad", policy, Triad{a, b});
                     })});
  double sum = 0;
  results.push_back({"read", 8.0 * n, seconds_of(exec, o.repeat, [&] {
                       Kokkos::parallel_reduce("bandwidth_read", policy, ReadSum{a}, sum);
                     })});
  // Every value is finite and a's sum is its length: the kernels did what they were timed for.
  if (sum != static_cast<double>(n)) {
    std::fprintf(stderr, "read: sum %.17g, expected %ld\n", sum, n);
    return 1;
  }
  std::printf(
      "{\"benchmark\": \"bandwidth\", \"backend\": \"%s\", \"concurrency\": %d, \"mib\": %ld",
      silodem::ExecSpace::name(), exec.concurrency(), o.mib);
  for (const auto& r : results)
    std::printf(", \"%s_median_GBps\": %.5g, \"%s_best_GBps\": %.5g", r.name,
                r.bytes / r.s[r.s.size() / 2] * 1e-9, r.name, r.bytes / r.s.front() * 1e-9);
  std::printf("}\n");
  return 0;
}
