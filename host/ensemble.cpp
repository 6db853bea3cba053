#include "host/ensemble.hpp"

#include <algorithm>
#include <atomic>
#include <chrono>
#include <cmath>
#include <condition_variable>
#include <csignal>
#include <cstdio>
#include <filesystem>
#include <limits>
#include <memory>
#include <mutex>
#include <sstream>
#include <thread>

#include <fmt/core.h>
#include <toml++/toml.h>

#include "host/output.hpp"
#include "host/protocol.hpp"
#include "host/run.hpp"
#include "host/silo_device.hpp"
#include "kernels/simulation.hpp"

namespace silodem {

namespace fs = std::filesystem;
using Clock = std::chrono::steady_clock;

namespace {

std::string trim(const std::string& s) {
  const size_t a = s.find_first_not_of(" \t"), b = s.find_last_not_of(" \t");
  return a == std::string::npos ? "" : s.substr(a, b - a + 1);
}

std::string toml_text(const toml::node& n) {
  std::ostringstream o;
  n.visit([&](const auto& v) { o << v; });
  return o.str();
}

std::atomic<int> g_signal{0};
extern "C" void on_ensemble_signal(int s) {
  g_signal = s;
}

// A replica's protocol is unwound when the ensemble stops before it is done.
struct Aborted {};

// Whose turn it is to use the engine: the coordinator (-1) or one replica's thread.
class Baton {
 public:
  // Coordinator: replica k runs until it asks for steps (or ends); returns then.
  void hand_to(int k) {
    std::unique_lock<std::mutex> l(m_);
    turn_ = k;
    cv_.notify_all();
    cv_.wait(l, [&] { return turn_ == -1; });
  }
  // Replica k: gives the engine back and waits for its next turn.
  void give_back(int k) {
    std::unique_lock<std::mutex> l(m_);
    turn_ = -1;
    cv_.notify_all();
    cv_.wait(l, [&] { return turn_ == k; });
  }
  void wait_for(int k) {
    std::unique_lock<std::mutex> l(m_);
    cv_.wait(l, [&] { return turn_ == k; });
  }
  void done(int) {
    std::unique_lock<std::mutex> l(m_);
    turn_ = -1;
    cv_.notify_all();
  }

 private:
  std::mutex m_;
  std::condition_variable cv_;
  int turn_ = -1;
};

struct Member {
  const Scene* scene = nullptr;
  PreparedSilo prep;
  std::string dir;
  std::vector<std::string> overrides;
  std::unique_ptr<SiloDevice> dev;
  std::unique_ptr<Protocol> proto;
  std::unique_ptr<SnapshotWriter> writer;
  long remaining = 0;  // steps the protocol asked for that the ensemble has not yet done
  double particle_steps = 0;
  bool done = false, aborted = false;
  std::string error;  // why it stopped early
  nlohmann::json summary;
};

}  // namespace

std::vector<std::vector<std::string>> replica_overrides(const std::string& base_toml,
                                                        const std::vector<std::string>& overrides,
                                                        int n) {
  if (n < 1) throw SceneError(fmt::format("--replicas {}: must be at least 1", n));
  toml::table base;
  try {
    base = toml::parse(base_toml);
  } catch (const toml::parse_error&) {
    // The scene's own parse reports it, with its place.
  }
  std::vector<std::vector<std::string>> out(n);
  bool seed_listed = false;
  std::int64_t seed = base.at_path("protocol.seed").value<std::int64_t>().value_or(1);
  for (const std::string& o : overrides) {
    const size_t eq = o.find('=');
    bool list = false;
    toml::table v;
    std::string key;
    if (eq != std::string::npos) {
      key = trim(o.substr(0, eq));
      try {
        v = toml::parse("v = " + o.substr(eq + 1));
        if (const toml::array* a = v["v"].as_array()) {
          const toml::node* in_base = base.at_path(key).node();
          const bool of_arrays = !a->empty() && (*a)[0].is_array();
          list = (in_base && in_base->is_array()) ? of_arrays : true;
        }
      } catch (const toml::parse_error&) {
        // A bare word: one value for every replica (the scene parser takes it as a string).
      }
    }
    if (!list) {
      for (auto& r : out) r.push_back(o);
      if (key == "protocol.seed") seed = v["v"].value<std::int64_t>().value_or(seed);
      continue;
    }
    const toml::array& a = *v["v"].as_array();
    if (static_cast<int>(a.size()) != n)
      throw SceneError(fmt::format(
          "--set {}: a list of {} values for {} replicas; give one value per replica (a list "
          "of {}), or one value for all",
          key, a.size(), n, n));
    for (int k = 0; k < n; ++k) out[k].push_back(key + "=" + toml_text(a[static_cast<size_t>(k)]));
    if (key == "protocol.seed") seed_listed = true;
  }
  if (!seed_listed)
    for (int k = 0; k < n; ++k) out[k].push_back(fmt::format("protocol.seed={}", seed + k));
  return out;
}

int run_silo_ensemble(const std::vector<Scene>& scenes,
                      const std::vector<std::vector<std::string>>& overrides,
                      const std::vector<std::string>& dirs, const std::vector<std::string>& records,
                      const SiloRunOptions& options) {
  const int n = static_cast<int>(scenes.size());
  if (static_cast<int>(dirs.size()) != n)
    throw std::invalid_argument(
        fmt::format("{} output directories for {} replicas", dirs.size(), n));
  if (n < 1) throw std::invalid_argument("an ensemble needs at least one replica");
  for (int r = 0; r < n; ++r)
    if (!scenes[r].is_silo || scenes[r].kind != scenes[0].kind)
      throw std::invalid_argument(
          fmt::format("replica {}: --replicas runs silo scenes of one kind ({}), not {}", r,
                      scenes[0].kind, scenes[r].kind));
  std::vector<Member> m(n);
  std::vector<SystemSpec> systems;
  for (int r = 0; r < n; ++r) {
    m[r].scene = &scenes[r];
    m[r].prep = prepare_silo(scenes[r]);
    m[r].dir = dirs[r];
    if (r < static_cast<int>(overrides.size())) m[r].overrides = overrides[r];
    systems.push_back(m[r].prep.system);
  }
  // Built first: what the replicas may not differ in surfaces before any file exists.
  Simulation sim(systems);
  for (const std::string& rec : records) {
    if (fs::path(rec).has_parent_path()) fs::create_directories(fs::path(rec).parent_path());
    fs::remove(rec);
  }
  Baton baton;
  std::atomic<bool> abort{false};
  for (int r = 0; r < n; ++r) {
    sim.enable_silo(silo_planes(scenes[r].silo.geometry), r);
    fs::create_directories(m[r].dir);
    fs::remove(fs::path(m[r].dir) / "summary.json");
    m[r].writer = std::make_unique<SnapshotWriter>(m[r].dir, "particles");
    m[r].dev = std::make_unique<SiloDevice>(sim, scenes[r].silo, r, [&, r](long steps) {
      m[r].remaining = steps;
      baton.give_back(r);
      if (abort) throw Aborted{};
    });
    m[r].dev->set_writer(m[r].writer.get());
    m[r].proto = std::make_unique<Protocol>(scenes[r].silo.protocol, *m[r].dev);
  }
  const bool quiet = options.base.quiet;
  const bool json_progress = options.base.progress == ProgressFormat::json;
  if (!quiet && !json_progress)
    std::fprintf(stderr,
                 "silodem: ensemble of %d %s replicas, %ld grains and %ld avalanches each, backend "
                 "%s\n",
                 n, scenes[0].kind.c_str(), scenes[0].silo.protocol.grain_count,
                 scenes[0].silo.protocol.avalanches, Runtime::backend().c_str());

  const auto t_start = Clock::now();
  auto wall = [&] { return std::chrono::duration<double>(Clock::now() - t_start).count(); };
  double compute_seconds = 0;
  // The protocol of replica r, in its own thread; it touches the engine only on its turn.
  auto body = [&](int r) {
    Member& me = m[r];
    baton.wait_for(r);
    try {
      ProtocolState last = me.proto->state();
      bool more = true;
      while (more) {
        try {
          more = me.proto->advance();
        } catch (const ProtocolError& e) {
          me.error = e.what();
          more = false;
        }
        if (last == ProtocolState::settle && me.proto->state() == ProtocolState::flow)
          me.writer->write(sim.snapshot(r));  // the settled pile, orifice just opened
        last = me.proto->state();
      }
      if (me.error.empty()) me.error = me.proto->stop_reason();
      me.summary =
          write_silo_outputs(me.dir, *me.scene, me.prep, sim, *me.dev, *me.proto, *me.writer,
                             me.error, wall(), compute_seconds, me.particle_steps);
    } catch (const Aborted&) {
      me.aborted = true;
    } catch (const std::exception& e) {
      me.error = e.what();
      me.aborted = true;
    }
    me.done = true;
    baton.done(r);
  };
  std::vector<std::thread> threads;
  for (int r = 0; r < n; ++r) threads.emplace_back(body, r);
  for (int r = 0; r < n; ++r) baton.hand_to(r);

  std::signal(SIGINT, on_ensemble_signal);
  std::signal(SIGTERM, on_ensemble_signal);
  std::unique_ptr<BlowUpError> blow_up;
  std::string failure;
  auto last_report = Clock::now();
  long total_target = 0;
  for (const Scene& s : scenes) total_target += s.silo.protocol.avalanches;
  for (;;) {
    long steps = std::numeric_limits<long>::max();
    for (int r = 0; r < n; ++r) {
      if (m[r].done) {
        sim.set_active(r, false);
        continue;
      }
      steps = std::min(steps, m[r].remaining);
    }
    if (steps == std::numeric_limits<long>::max()) break;
    if (g_signal != 0) {
      failure = fmt::format("interrupted by signal {}", static_cast<int>(g_signal));
      break;
    }
    const auto c0 = Clock::now();
    try {
      sim.advance(steps);
    } catch (const BlowUpError& e) {
      blow_up = std::make_unique<BlowUpError>(e);
      break;
    } catch (const std::exception& e) {
      failure = e.what();
      break;
    }
    compute_seconds += std::chrono::duration<double>(Clock::now() - c0).count();
    for (int r = 0; r < n; ++r)
      if (!m[r].done) {
        m[r].remaining -= steps;
        m[r].particle_steps += static_cast<double>(steps) * sim.grain_count(r);
      }
    for (int r = 0; r < n; ++r)
      if (!m[r].done && m[r].remaining == 0) baton.hand_to(r);
    if (!quiet && std::chrono::duration<double>(Clock::now() - last_report).count() >=
                      options.base.progress_interval) {
      last_report = Clock::now();
      long counted = 0, finished = 0;
      double psteps = 0;
      for (const Member& q : m) {
        counted += q.proto->counted();
        finished += q.done ? 1 : 0;
        psteps += q.particle_steps;
      }
      const double rate = psteps / std::max(compute_seconds, 1e-12);
      if (json_progress)
        std::fprintf(stderr, "%s\n",
                     nlohmann::json{{"replicas_done", finished},
                                    {"replicas", n},
                                    {"avalanches", counted},
                                    {"avalanches_target", total_target},
                                    {"steps", sim.step_count()},
                                    {"wall_seconds", wall()},
                                    {"compute_seconds", compute_seconds},
                                    {"particle_steps", psteps},
                                    {"particle_steps_per_second", rate}}
                         .dump()
                         .c_str());
      else
        std::fprintf(
            stderr, "  ensemble %ld/%d done  avalanches %ld/%ld  step %ld  %.3g particle-steps/s\n",
            finished, n, counted, total_target, sim.step_count(), rate);
    }
  }
  // Whatever is still running is unwound: it ends at its next turn.
  abort = true;
  for (int r = 0; r < n; ++r)
    if (!m[r].done) baton.hand_to(r);
  for (std::thread& t : threads) t.join();

  double psteps = 0;
  bool complete = !blow_up && failure.empty();
  nlohmann::json members = nlohmann::json::array();
  int exit_code = 0;
  for (int r = 0; r < n; ++r) {
    psteps += m[r].particle_steps;
    const bool ok = !m[r].aborted && m[r].error.empty();
    complete = complete && ok;
    if (!ok && exit_code == 0) exit_code = 3;
    nlohmann::json j{{"replica", r},
                     {"dir", m[r].dir},
                     {"seed", scenes[r].silo.seed},
                     {"overrides", m[r].overrides},
                     {"complete", ok}};
    if (!m[r].error.empty()) j["stop_reason"] = m[r].error;
    for (const char* k : {"mean_avalanche", "stderr_avalanche", "n_avalanches", "mean_flow_rate",
                          "pi2", "pi3", "timestep", "simulated_time"})
      if (m[r].summary.contains(k)) j[k] = m[r].summary[k];
    members.push_back(j);
  }
  const double w = wall();
  nlohmann::json e{{"silodem_version", SILODEM_VERSION},
                   {"replicas", n},
                   {"complete", complete},
                   {"backend", Runtime::backend()},
                   {"precision", Runtime::precision()},
                   {"steps", sim.step_count()},
                   {"wall_seconds", w},
                   {"compute_seconds", compute_seconds},
                   {"particle_steps", psteps},
                   {"particle_steps_per_second", psteps / std::max(compute_seconds, 1e-12)},
                   {"members", members}};
  if (!failure.empty()) e["stop_reason"] = failure;
  if (blow_up) e["stop_reason"] = blow_up->what();
  for (const std::string& rec : records) write_json_atomically(rec, e);
  if (blow_up)
    return report_blow_up(fs::path(records.front()).parent_path().string(), sim, *blow_up);
  if (g_signal != 0) {
    std::fprintf(stderr, "silodem: ensemble interrupted (signal %d); no checkpoint is kept\n",
                 static_cast<int>(g_signal));
    return 128 + g_signal;
  }
  if (!failure.empty()) {
    std::fprintf(stderr, "silodem: ensemble failed: %s\n", failure.c_str());
    return 1;
  }
  if (!quiet) {
    for (int r = 0; r < n; ++r) {
      const nlohmann::json& j = members[r];
      std::fprintf(
          stderr, "  replica %3d  seed %-6s  <s> = %s%s\n", r,
          std::to_string(scenes[r].silo.seed).c_str(),
          j.contains("mean_avalanche")
              ? fmt::format("{:.4g} +- {:.2g} ({} avalanches)", j["mean_avalanche"].get<double>(),
                            j["stderr_avalanche"].get<double>(), j["n_avalanches"].get<long>())
                    .c_str()
              : "-",
          j.contains("stop_reason") ? ("  stopped: " + j["stop_reason"].get<std::string>()).c_str()
                                    : "");
    }
    std::fprintf(stderr,
                 "silodem: %d replicas, %ld steps in %.4g s wall (%.3g particle-steps/s over the "
                 "ensemble); %s\n",
                 n, sim.step_count(), w, psteps / std::max(compute_seconds, 1e-12),
                 records.front().c_str());
  }
  return exit_code;
}

}  // namespace silodem
