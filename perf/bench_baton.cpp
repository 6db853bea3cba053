// Benchmark: the cost of one turn of an ensemble's baton (host/baton.hpp), the hand-over from
// the coordinator to a member's protocol thread and back, with nothing done in the turn. An
// ensemble of N silos has N such threads asleep while one runs; the benchmark hands turns to
// them in order, as a grid's shared stop does, and reports the median over repeats.
//
//   silodem_bench_baton [--members N]... [--turns T] [--repeat R]
//
// Default: members 8, 64 and 240 (the quasi-2D reference sweep), 20 000 turns, 5 repeats.
// One JSON line per member count: {"members", "turns", "median_us_per_turn", "best_us_per_turn"}.
#include <CLI/CLI.hpp>

#include <algorithm>
#include <chrono>
#include <cstdio>
#include <thread>
#include <vector>

#include "host/baton.hpp"

namespace {

// Seconds for `turns` turns handed round-robin among `members` threads.
double time_turns(int members, long turns) {
  silodem::Baton baton(members);
  std::vector<long> wanted(static_cast<size_t>(members), turns / members);
  for (long t = 0; t < turns % members; ++t) ++wanted[static_cast<size_t>(t)];
  std::vector<std::thread> threads;
  for (int k = 0; k < members; ++k)
    threads.emplace_back([&, k] {
      baton.wait_for(k);
      for (long left = wanted[static_cast<size_t>(k)]; left > 0; --left) baton.give_back(k);
      baton.done(k);
    });
  // Each thread's first turn, its start-up, before the clock starts: each then sleeps in
  // give_back as in a running ensemble.
  for (int k = 0; k < members; ++k) baton.hand_to(k);
  const auto t0 = std::chrono::steady_clock::now();
  for (long t = members; t < turns + members; ++t) baton.hand_to(static_cast<int>(t % members));
  const double s = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  for (std::thread& th : threads) th.join();
  return s;
}

}  // namespace

int main(int argc, char** argv) {
  CLI::App app{"the cost of one turn of an ensemble's baton (host/baton.hpp)"};
  std::vector<int> members{8, 64, 240};
  long turns = 20000;
  int repeat = 5;
  app.add_option("--members", members, "member threads (repeatable)")->check(CLI::Range(1, 100000));
  app.add_option("--turns", turns, "turns per repeat")->check(CLI::Range(1L, 1000000000L));
  app.add_option("--repeat", repeat, "repeats per member count")->check(CLI::Range(1, 1000));
  CLI11_PARSE(app, argc, argv);
  for (int n : members) {
    std::vector<double> us;
    for (int r = 0; r < repeat; ++r) us.push_back(1e6 * time_turns(n, turns) / turns);
    std::sort(us.begin(), us.end());
    std::printf(
        "{\"members\": %d, \"turns\": %ld, \"median_us_per_turn\": %.3g, "
        "\"best_us_per_turn\": %.3g}\n",
        n, turns, us[us.size() / 2], us.front());
  }
  return 0;
}
