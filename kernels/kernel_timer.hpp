// Time per kernel, by label, through the Kokkos Tools callbacks: no external tool needed.
// Each kernel is fenced at its end, so device timings are real (and the loop a bit slower);
// use it to split a step into its parts, not to time the step.
#pragma once

#include <Kokkos_Core.hpp>

#include <algorithm>
#include <chrono>
#include <cstdio>
#include <map>
#include <string>
#include <vector>

namespace silodem::perf {

class KernelTimer {
 public:
  static void enable() {
    namespace KT = Kokkos::Tools::Experimental;
    KT::set_begin_parallel_for_callback(&begin);
    KT::set_begin_parallel_reduce_callback(&begin);
    KT::set_begin_parallel_scan_callback(&begin);
    KT::set_end_parallel_for_callback(&end);
    KT::set_end_parallel_reduce_callback(&end);
    KT::set_end_parallel_scan_callback(&end);
  }
  static void reset() { totals().clear(); }
  static std::string report_string() {
    std::string s;
    char line[256];
    double sum = 0;
    for (const auto& r : totals()) sum += r.second.first;
    std::vector<std::pair<std::string, std::pair<double, long>>> rows(totals().begin(),
                                                                      totals().end());
    std::sort(rows.begin(), rows.end(),
              [](const auto& a, const auto& b) { return a.second.first > b.second.first; });
    for (const auto& r : rows) {
      std::snprintf(line, sizeof line, "  %-44s %10.4g s %6.1f %%  %9ld calls  %9.3g us/call\n",
                    r.first.c_str(), r.second.first, 100 * r.second.first / sum, r.second.second,
                    1e6 * r.second.first / r.second.second);
      s += line;
    }
    return s;
  }
  static void report(FILE* out, double per = 1.0, const char* unit = "s") {
    std::vector<std::pair<std::string, std::pair<double, long>>> rows(totals().begin(),
                                                                      totals().end());
    std::sort(rows.begin(), rows.end(),
              [](const auto& a, const auto& b) { return a.second.first > b.second.first; });
    double sum = 0;
    for (const auto& r : rows) sum += r.second.first;
    for (const auto& r : rows)
      std::fprintf(out, "  %-48s %10.4g %s %6.1f %%  (%ld calls)\n", r.first.c_str(),
                   r.second.first / per, unit, 100 * r.second.first / sum, r.second.second);
  }

 private:
  using Clock = std::chrono::steady_clock;
  static std::map<std::string, std::pair<double, long>>& totals() {
    static std::map<std::string, std::pair<double, long>> t;
    return t;
  }
  static std::vector<std::pair<std::string, Clock::time_point>>& open() {
    static std::vector<std::pair<std::string, Clock::time_point>> o;
    return o;
  }
  static void begin(const char* name, uint32_t, uint64_t* id) {
    Kokkos::fence("silodem::perf::KernelTimer::begin");
    open().push_back({name, Clock::now()});
    *id = open().size() - 1;
  }
  static void end(uint64_t id) {
    Kokkos::fence("silodem::perf::KernelTimer::end");
    auto& [name, t0] = open()[id];
    auto& slot = totals()[name];
    slot.first += std::chrono::duration<double>(Clock::now() - t0).count();
    slot.second += 1;
    if (id + 1 == open().size()) open().pop_back();
  }
};

}  // namespace silodem::perf
