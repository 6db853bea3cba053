// A Kokkos Tools library: where the host waits on the device. Counts and times every fence and
// deep copy by label, from any thread, and writes the table at Kokkos::finalize. On a GPU each
// fence is a round trip in which the device runs dry; the table says which calls make them
// (an ensemble's protocol turns, the list builds, the looks at the drift watch). A second
// table counts View allocations by memory space and label: on a GPU each is a driver call,
// and freeing device memory waits for the device.
//   KOKKOS_TOOLS_LIBS=/path/to/libsilodem_host_waits.so silodem run ...
//   SILODEM_HOST_WAITS_OUT=FILE  the table's file (default: stderr)
// Standalone: the tools interface is a C ABI, so the library needs no Kokkos to build.
#include <algorithm>
#include <chrono>
#include <cstdint>
#include <cstdio>
#include <cstdlib>
#include <map>
#include <mutex>
#include <string>
#include <vector>

namespace {

using Clock = std::chrono::steady_clock;

struct Tally {
  long count = 0;
  double seconds = 0;
};

struct Open {
  std::string key;
  Clock::time_point start;
};

std::mutex mu;
std::map<std::string, Tally> tallies;
struct Allocations {
  long count = 0;
  double bytes = 0;
};
std::map<std::string, Allocations> allocations;
std::map<std::uint64_t, Open> open_fences;
std::uint64_t next_handle = 1;
// Deep copies do not nest and carry no handle: one open copy per thread.
thread_local Open open_copy;

void close(const Open& o) {
  Tally& t = tallies[o.key];
  ++t.count;
  t.seconds += std::chrono::duration<double>(Clock::now() - o.start).count();
}

}  // namespace

struct SpaceHandle {
  char name[64];
};

extern "C" void kokkosp_init_library(const int, const std::uint64_t, const std::uint32_t, void*) {}

extern "C" void kokkosp_begin_fence(const char* name, const std::uint32_t, std::uint64_t* handle) {
  const std::lock_guard<std::mutex> lock(mu);
  *handle = next_handle++;
  open_fences[*handle] = {std::string("fence  ") + name, Clock::now()};
}

extern "C" void kokkosp_end_fence(const std::uint64_t handle) {
  const std::lock_guard<std::mutex> lock(mu);
  const auto it = open_fences.find(handle);
  if (it == open_fences.end()) return;
  close(it->second);
  open_fences.erase(it);
}

extern "C" void kokkosp_begin_deep_copy(SpaceHandle dst, const char* dst_name, const void*,
                                        SpaceHandle src, const char* src_name, const void*,
                                        std::uint64_t) {
  open_copy = {
      std::string("copy   ") + src.name + "->" + dst.name + " " + src_name + " -> " + dst_name,
      Clock::now()};
}

extern "C" void kokkosp_end_deep_copy() {
  const std::lock_guard<std::mutex> lock(mu);
  if (!open_copy.key.empty()) close(open_copy);
  open_copy.key.clear();
}

extern "C" void kokkosp_allocate_data(const SpaceHandle space, const char* label, const void*,
                                      const std::uint64_t size) {
  const std::lock_guard<std::mutex> lock(mu);
  Allocations& a = allocations[std::string(space.name) + " " + (*label ? label : "(none)")];
  ++a.count;
  a.bytes += static_cast<double>(size);
}

extern "C" void kokkosp_finalize_library() {
  const std::lock_guard<std::mutex> lock(mu);
  std::vector<std::pair<std::string, Tally>> rows(tallies.begin(), tallies.end());
  std::sort(rows.begin(), rows.end(),
            [](const auto& a, const auto& b) { return a.second.seconds > b.second.seconds; });
  const char* path = std::getenv("SILODEM_HOST_WAITS_OUT");
  FILE* f = path ? std::fopen(path, "w") : stderr;
  if (!f) {
    std::fprintf(stderr, "host_waits: cannot write %s\n", path);
    f = stderr;
  }
  double total = 0;
  for (const auto& r : rows) total += r.second.seconds;
  // A deep copy's time includes the fences it makes: the sum counts those twice.
  std::fprintf(f, "host waits: %zu labels, %.4g s summed over fences and deep copies\n",
               rows.size(), total);
  std::fprintf(f, "%10s %10s %9s  %s\n", "count", "seconds", "us each", "label");
  for (const auto& [key, t] : rows)
    std::fprintf(f, "%10ld %10.4f %9.2f  %s\n", t.count, t.seconds, 1e6 * t.seconds / t.count,
                 key.c_str());
  std::vector<std::pair<std::string, Allocations>> allocs(allocations.begin(), allocations.end());
  std::sort(allocs.begin(), allocs.end(),
            [](const auto& a, const auto& b) { return a.second.count > b.second.count; });
  long n_alloc = 0;
  for (const auto& a : allocs) n_alloc += a.second.count;
  std::fprintf(f, "\nallocations: %zu labels, %ld in all\n", allocs.size(), n_alloc);
  std::fprintf(f, "%10s %12s  %s\n", "count", "MB in all", "space and label");
  for (const auto& [key, a] : allocs)
    std::fprintf(f, "%10ld %12.3f  %s\n", a.count, 1e-6 * a.bytes, key.c_str());
  if (f != stderr) std::fclose(f);
}
