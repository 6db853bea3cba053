#include "host/ensemble.hpp"

#include <algorithm>
#include <atomic>
#include <chrono>
#include <cmath>
#include <csignal>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <limits>
#include <memory>
#include <sstream>
#include <thread>
#include <tuple>

#include <fmt/core.h>
#include <toml++/toml.h>

#include "host/baton.hpp"
#include "host/checkpoint.hpp"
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

struct Member {
  Scene scene;
  PreparedSilo prep;
  std::string dir;
  std::vector<std::string> overrides;
  std::unique_ptr<SiloDevice> dev;
  std::unique_ptr<Protocol> proto;
  std::unique_ptr<SnapshotWriter> writer;
  long remaining = 0;  // steps the protocol asked for that the ensemble has not yet done
  double particle_steps = 0;
  double wall_before = 0;     // wall seconds of earlier sessions (resumed)
  double compute_before = 0;  // compute seconds of earlier sessions (resumed)
  long saved_wave = 0;        // the last checkpoint wave it answered
  bool finished_before = false, restored = false;
  long resumed_from_step = 0;
  bool done = false, aborted = false;
  bool blown_up = false;  // frozen by the blow-up watch while the others went on
  std::string error;      // why it stopped early
  nlohmann::json summary;
};

long blown_up_count(const std::vector<Member>& m) {
  return std::count_if(m.begin(), m.end(), [](const Member& x) { return x.blown_up; });
}

}  // namespace

std::vector<std::vector<std::string>> replica_overrides(const std::string& base_toml,
                                                        const std::vector<std::string>& overrides,
                                                        int n) {
  if (n < 1) throw SceneError(fmt::format("--replicas {}: must be at least 1", n));
  toml::table base;
  bool parsed = false;
  try {
    base = toml::parse(base_toml);
    parsed = true;
  } catch (const toml::parse_error&) {
    // The scene's own parse reports it, with its place.
  }
  // Before the per-replica seeds are added: a particle scene would reject [protocol] with a
  // message about a key the user never wrote.
  // A scene without scene.kind is a particle scene; --set scene.kind=... counts, last one.
  std::string kind = base.at_path("scene.kind").value<std::string>().value_or("particles");
  for (const std::string& o : overrides)
    if (trim(o.substr(0, o.find('='))) == "scene.kind" && o.find('=') != std::string::npos) {
      toml::table v;
      try {
        v = toml::parse("v = " + o.substr(o.find('=') + 1));
        kind = v["v"].value<std::string>().value_or(kind);
      } catch (const toml::parse_error&) {
        kind = trim(o.substr(o.find('=') + 1));  // a bare word
      }
    }
  if (parsed && kind != "silo_quasi2d" && kind != "silo3d")
    throw SceneError(fmt::format(
        "--replicas {}: an ensemble is of silo scenes (scene.kind = \"silo_quasi2d\" or "
        "\"silo3d\"); this scene's kind is \"{}\"",
        n, kind));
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

int run_silo_ensemble(const std::vector<EnsembleMember>& members,
                      const std::vector<std::string>& records, const SiloRunOptions& options,
                      bool resume) {
  const int n = static_cast<int>(members.size());
  if (n < 1) throw std::invalid_argument("an ensemble needs at least one replica");
  std::vector<Member> m(n);
  std::vector<int> live;  // members in the engine, in replica order
  for (int k = 0; k < n; ++k) {
    Member& me = m[k];
    me.dir = members[k].dir;
    me.overrides = members[k].overrides;
    const fs::path dir(me.dir);
    // Blown up in an earlier session: rerunning it would replay the same blow-up.
    if (resume && fs::exists(dir / "blowup.json") && !fs::exists(dir / "summary.json")) {
      me.finished_before = me.done = me.blown_up = true;
      me.error = read_json_file(dir / "blowup.json").value("message", std::string("blew up"));
      continue;
    }
    if (resume && fs::exists(dir / "summary.json")) {
      me.finished_before = me.done = true;
      me.summary = read_json_file(dir / "summary.json");
      if (!me.summary.value("complete", false))
        me.error = me.summary.value("stop_reason", std::string("stopped early"));
      continue;
    }
    me.restored = resume && fs::exists(dir / "checkpoint.h5");
    me.scene = members[k].scene;
    if (me.restored) {
      const Checkpoint c = read_checkpoint((dir / "checkpoint.h5").string());
      me.scene = parse_scene(c.scene_toml, c.scene_source, me.dir);
    }
    if (!me.scene.is_silo)
      throw std::invalid_argument(
          fmt::format("{}: an ensemble runs silo scenes, not {}", me.dir, me.scene.kind));
    try {
      me.prep = prepare_silo(me.scene);
    } catch (const std::invalid_argument& e) {
      throw std::invalid_argument(fmt::format("replica {} ({}): {}", k, me.dir, e.what()));
    }
    live.push_back(k);
  }
  for (int k : live) {
    const Scene& a = m[live.front()].scene;
    const Scene& b = m[k].scene;
    if (b.kind != a.kind)
      throw std::invalid_argument(
          fmt::format("{}: {} in an ensemble of {} scenes", m[k].dir, b.kind, a.kind));
    // The keys the shared domain and list are made of, named before the engine would only
    // say that the domain or the skin differs.
    const SiloGeometry &ga = a.silo.geometry, &gb = b.silo.geometry;
    const bool q2d = ga.kind == SiloKind::quasi2d;
    for (const auto& [key, va, vb] :
         {std::tuple<const char*, double, double>{"scene.grain_diameter", ga.grain_diameter,
                                                  gb.grain_diameter},
          {q2d ? "scene.width" : "scene.diameter", ga.width, gb.width},
          {"scene.thickness", q2d ? ga.thickness : 0.0, q2d ? gb.thickness : 0.0},
          {"scene.height", ga.height, gb.height},
          {"scene.outlet_depth", ga.outlet_depth, gb.outlet_depth},
          {"run.skin", a.run.skin, b.run.skin}})
      if (va != vb)
        throw std::invalid_argument(fmt::format(
            "replica {}: {} = {} differs from replica {}'s {}; the replicas of an ensemble "
            "share the domain (silo width, height, thickness, diameter, outlet depth), the "
            "grain diameter and the skin",
            k, key, vb, live.front(), va));
  }
  if (live.empty()) {
    const bool any_blown = blown_up_count(m) > 0;
    if (!options.base.quiet)
      std::fprintf(stderr, "silodem: every replica is already done%s\n",
                   any_blown ? " (some blew up: see their blowup.json)" : "");
    return any_blown ? kExitBlowUp : 0;
  }
  // Built first: what the replicas may not differ in surfaces before any file is touched.
  std::vector<SystemSpec> systems;
  std::vector<EngineState> states;
  std::vector<nlohmann::json> meta(n);
  bool any_restored = false;
  for (int k : live) {
    systems.push_back(m[k].prep.system);
    any_restored = any_restored || m[k].restored;
  }
  if (any_restored)
    for (int k : live) {
      if (m[k].restored) {
        Checkpoint c = read_checkpoint((fs::path(m[k].dir) / "checkpoint.h5").string());
        meta[k] = c.meta;
        m[k].resumed_from_step = c.engine.steps;
        states.push_back(std::move(c.engine));
      } else {
        // A fresh replica joins at its step 0: the state of an engine that has just started.
        states.push_back(Simulation(m[k].prep.system).save_state());
      }
    }
  std::unique_ptr<Simulation> sim_owner = any_restored
                                              ? std::make_unique<Simulation>(systems, states)
                                              : std::make_unique<Simulation>(systems);
  Simulation& sim = *sim_owner;
  Baton baton(n);
  std::atomic<bool> abort{false};
  std::atomic<long> wave{0};  // checkpoint requests: each live replica answers at its next chunk
  nlohmann::json listing = nlohmann::json::array();
  for (int k = 0; k < n; ++k)
    listing.push_back(
        {{"replica", k}, {"dir", fs::absolute(m[k].dir).string()}, {"overrides", m[k].overrides}});
  for (const std::string& rec : records) {
    if (fs::path(rec).has_parent_path()) fs::create_directories(fs::path(rec).parent_path());
    // Written at the start so that `silodem resume` finds the members of an interrupted one.
    write_json_atomically(rec, {{"replicas", n}, {"complete", false}, {"members", listing}});
  }
  for (size_t q = 0; q < live.size(); ++q) {
    const int k = live[q], r = static_cast<int>(q);
    Member& me = m[k];
    fs::create_directories(me.dir);
    fs::remove(fs::path(me.dir) / "summary.json");
    for (const char* stale : {"blowup.json", "blowup.h5", "blowup.xdmf"})
      fs::remove(fs::path(me.dir) / stale);
    if (!me.restored) {
      fs::remove(fs::path(me.dir) / "checkpoint.h5");
      fs::remove(fs::path(me.dir) / "avalanches.csv");
      write_text_atomically((fs::path(me.dir) / "scene.toml").string(), me.scene.resolved_toml);
      sim.enable_silo(silo_planes(me.scene.silo.geometry), r);
    }
    // Only now, with the ensemble's checks passed, may a member's scene.toml be put aside.
    if (me.restored) reconcile_run_scene(me.dir, me.scene);
    me.writer =
        std::make_unique<SnapshotWriter>(me.dir, "particles", me.restored, me.resumed_from_step);
    me.dev = std::make_unique<SiloDevice>(sim, me.scene.silo, r, [&, k](long steps) {
      m[k].remaining = steps;
      baton.give_back(k);
      if (abort || m[k].blown_up) throw Aborted{};
    });
    me.dev->set_writer(me.writer.get());
    if (me.restored) me.dev->restore(meta[k].at("device"));
    me.proto = std::make_unique<Protocol>(me.scene.silo.protocol, *me.dev);
    if (me.restored) {
      me.proto->restore(meta[k].at("protocol"));
      me.wall_before = meta[k].at("driver").at("wall_seconds");
      me.particle_steps = me.dev->particle_steps();
      me.compute_before = me.dev->compute_seconds();
    }
  }
  const Scene& first = m[live.front()].scene;
  const bool quiet = options.base.quiet;
  const bool json_progress = options.base.progress == ProgressFormat::json;
  if (!quiet && !json_progress)
    std::fprintf(stderr,
                 "silodem: ensemble of %zu %s replicas%s, %ld grains and %ld avalanches each, "
                 "backend %s\n",
                 live.size(), first.kind.c_str(),
                 n > static_cast<int>(live.size())
                     ? fmt::format(" ({} already done)", n - live.size()).c_str()
                     : (any_restored ? " (resumed)" : ""),
                 first.silo.protocol.grain_count, first.silo.protocol.avalanches,
                 Runtime::backend().c_str());
  if (!quiet && !json_progress && live.size() > 1 && first.silo.protocol.align_steps == 1)
    std::fprintf(stderr,
                 "silodem: with protocol.align_steps = 1 each replica's protocol acts at steps of "
                 "its own and the ensemble stops for each; a grid of about a millisecond of "
                 "steps lets them share their stops (README, Grid)\n");

  const auto t_start = Clock::now();
  auto wall = [&] { return std::chrono::duration<double>(Clock::now() - t_start).count(); };
  double compute_seconds = 0;
  // Where the wall time outside the engine goes: the members' turns (their protocols between
  // two chunks) against the rest of the coordinator.
  long advance_calls = 0, member_turns = 0;
  double turn_seconds = 0;
  auto serve = [&](int k) {
    const auto t0 = Clock::now();
    baton.hand_to(k);
    turn_seconds += std::chrono::duration<double>(Clock::now() - t0).count();
    ++member_turns;
  };
  auto host_accounting = [&] {
    return nlohmann::json{{"advance_calls", advance_calls},
                          {"member_turns", member_turns},
                          {"turn_seconds", turn_seconds},
                          {"list_builds", sim.list_build_count()},
                          {"drift_looks", sim.look_count()}};
  };
  // The protocol of member k, in its own thread; it touches the engine only on its turn.
  auto body = [&](int k) {
    Member& me = m[k];
    const int r = me.dev->replica();
    baton.wait_for(k);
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
        // Between two chunks the protocol is whole: the moment a checkpoint can be taken.
        if (more && me.saved_wave < wave) {
          me.dev->set_accounting(me.compute_before + compute_seconds, me.particle_steps);
          save_silo_checkpoint(me.dir, me.scene, sim, *me.dev, *me.proto, me.wall_before + wall());
          me.saved_wave = wave;
        }
      }
      if (me.error.empty()) me.error = me.proto->stop_reason();
      me.summary =
          write_silo_outputs(me.dir, me.scene, me.prep, sim, *me.dev, *me.proto, *me.writer,
                             me.error, me.wall_before + wall(), me.compute_before + compute_seconds,
                             me.particle_steps, me.resumed_from_step);
      fs::remove(fs::path(me.dir) / "checkpoint.h5");
    } catch (const Aborted&) {
      me.aborted = true;
    } catch (const std::exception& e) {
      me.error = e.what();
      me.aborted = true;
    }
    me.done = true;
    baton.done(k);
  };
  std::vector<std::thread> threads;
  for (int k : live) threads.emplace_back(body, k);
  for (int k : live) baton.hand_to(k);

  std::signal(SIGINT, on_ensemble_signal);
  std::signal(SIGTERM, on_ensemble_signal);
  std::string failure;
  auto last_report = Clock::now(), last_checkpoint = Clock::now();
  long total_target = 0;
  for (int k : live) total_target += m[k].scene.silo.protocol.avalanches;
  // Where the ensemble stands, over the replicas of this session.
  const fs::path progress_path = fs::path(records.front()).parent_path() / "progress.json";
  auto progress = [&] {
    long counted = 0, finished = 0, blown = 0;
    double psteps = 0;
    // Where the members are in their protocols: the fill and settle of a large ensemble take
    // minutes before the first avalanche counts, and this says how far they have got.
    nlohmann::json states = nlohmann::json::object();
    for (int k : live) {
      counted += m[k].proto->counted();
      finished += m[k].done ? 1 : 0;
      blown += m[k].blown_up ? 1 : 0;
      psteps += m[k].particle_steps;
      const std::string s = m[k].blown_up ? "blown_up" : state_name(m[k].proto->state());
      states[s] = states.value(s, 0L) + 1;
    }
    return nlohmann::json{{"replicas_done", finished},
                          {"replicas", live.size()},
                          {"replicas_blown_up", blown},
                          {"avalanches", counted},
                          {"avalanches_target", total_target},
                          {"steps", sim.ensemble_step_count()},
                          {"wall_seconds", wall()},
                          {"compute_seconds", compute_seconds},
                          {"particle_steps", psteps},
                          {"particle_steps_per_second", psteps / std::max(compute_seconds, 1e-12)},
                          {"host", host_accounting()},
                          {"states", states}};
  };
  // A report, not a result: one that cannot be written is said once and the ensemble goes on
  // (its checkpoints and outputs, which matter, fail loudly on their own).
  bool progress_warned = false;
  auto write_progress = [&](const nlohmann::json& p) {
    try {
      write_json_atomically(progress_path.string(), p);
    } catch (const std::runtime_error& e) {
      if (!progress_warned)
        std::fprintf(stderr, "silodem: warning: %s; the ensemble goes on without it\n", e.what());
      progress_warned = true;
    }
  };
  // Stopping (a signal, or --stop-after-steps): a last checkpoint wave, then the end.
  bool stopping = false;
  int stop_signal = 0;
  // Whatever the coordinator meets (a progress file or blow-up report it cannot write, say)
  // ends the ensemble as a failure: the replica threads must still be unwound and joined
  // below, or their destructors would abort the process without a word.
  try {
    for (;;) {
      long steps = std::numeric_limits<long>::max();
      bool all_saved = true;
      for (size_t q = 0; q < live.size(); ++q) {
        const Member& me = m[live[q]];
        if (me.done) {
          sim.set_active(static_cast<int>(q), false);
          continue;
        }
        steps = std::min(steps, me.remaining);
        all_saved = all_saved && me.saved_wave == wave;
      }
      if (steps == std::numeric_limits<long>::max()) break;
      if (stopping && all_saved) break;
      if (!stopping && g_signal != 0) {
        stop_signal = g_signal;
        stopping = true;
        ++wave;
      }
      long latest = 0;
      for (size_t q = 0; q < live.size(); ++q)
        latest = std::max(latest, sim.step_count(static_cast<int>(q)));
      if (!stopping && options.stop_after_steps > 0 && latest >= options.stop_after_steps) {
        stopping = true;
        ++wave;
      }
      if (!stopping && options.checkpoint_every > 0 &&
          std::chrono::duration<double>(Clock::now() - last_checkpoint).count() >=
              options.checkpoint_every) {
        last_checkpoint = Clock::now();
        ++wave;
      }
      const auto c0 = Clock::now();
      std::vector<ReplicaFailure> failed;
      try {
        ++advance_calls;
        sim.advance(steps);
      } catch (const ReplicaBlowUps& e) {
        failed = e.failures;  // the others did every step
      } catch (const BlowUpError& e) {
        // An ensemble of one: the engine stopped at the check, as a single run does.
        failed.push_back(failure_of(sim, e));
      } catch (const std::exception& e) {
        failure = e.what();
        break;
      }
      compute_seconds += std::chrono::duration<double>(Clock::now() - c0).count();
      // Each replica that blew up gets its report and stops; the ensemble goes on without it.
      for (const ReplicaFailure& f : failed) {
        const int k = live[static_cast<size_t>(f.replica)];
        Member& me = m[k];
        // Its thread waits for its turn: the protocol is whole and not in use.
        write_avalanches_so_far(me.dir, *me.proto);
        report_replica_blow_up(me.dir, f, quiet, me.proto->counted());
        me.blown_up = true;
        me.error = f.message;
        if (!me.done) baton.hand_to(k);
      }
      for (size_t q = 0; q < live.size(); ++q) {
        Member& me = m[live[q]];
        if (me.done) continue;
        me.remaining -= steps;
        me.particle_steps += static_cast<double>(steps) * sim.grain_count(static_cast<int>(q));
      }
      for (int k : live)
        if (!m[k].done && m[k].remaining == 0) serve(k);
      if (std::chrono::duration<double>(Clock::now() - last_report).count() >=
          options.base.progress_interval) {
        last_report = Clock::now();
        const nlohmann::json p = progress();
        // Also when quiet: a sweep driver reads it to report on an ensemble that runs for hours.
        write_progress(p);
        if (!quiet && json_progress) std::fprintf(stderr, "%s\n", p.dump().c_str());
        if (!quiet && !json_progress)
          std::fprintf(stderr,
                       "  ensemble %ld/%zu done  avalanches %ld/%ld  step %ld  %.3g "
                       "particle-steps/s  (%s)\n",
                       p["replicas_done"].get<long>(), live.size(), p["avalanches"].get<long>(),
                       total_target, sim.ensemble_step_count(),
                       p["particle_steps_per_second"].get<double>(),
                       describe_states(p["states"]).c_str());
      }
    }
    write_progress(progress());
  } catch (const std::exception& e) {
    failure = e.what();
  }
  // Whatever is still running is unwound: it ends at its next turn.
  abort = true;
  for (int k : live)
    if (!m[k].done) baton.hand_to(k);
  for (std::thread& t : threads) t.join();

  double psteps = 0;
  bool complete = failure.empty();
  nlohmann::json listed = nlohmann::json::array();
  int exit_code = 0;
  std::vector<int> failed_members;
  for (int k = 0; k < n; ++k) {
    const Member& me = m[k];
    psteps += me.finished_before ? 0.0 : me.particle_steps;
    const bool ok = !me.aborted && me.error.empty();
    complete = complete && ok;
    if (!ok && !me.aborted && exit_code == 0) exit_code = 3;
    if (me.blown_up && exit_code != 1) exit_code = kExitBlowUp;
    // Stopped by an error of its own (its outputs could not be written, say), not by the
    // ensemble's stop: the run failed, whatever the others did.
    if (me.aborted && !me.blown_up && !me.error.empty()) {
      exit_code = 1;
      failed_members.push_back(k);
    }
    nlohmann::json j = listing[k];
    j["complete"] = ok;
    if (me.blown_up) j["blew_up"] = true;
    if (me.restored) j["resumed_from_step"] = me.resumed_from_step;
    if (me.proto) {  // where it stands (also for one stopped before it was done)
      j["state"] = state_name(me.proto->state());
      j["avalanches_counted"] = me.proto->counted();
      j["own_simulated_time"] = me.dev->step() * me.dev->timestep();
    }
    if (!me.error.empty()) j["stop_reason"] = me.error;
    for (const char* key :
         {"seed", "mean_avalanche", "stderr_avalanche", "n_avalanches", "mean_flow_rate", "pi2",
          "pi3", "timestep", "simulated_time", "settled", "unsettled", "neighbour_rebuilds"})
      if (me.summary.contains(key)) j[key] = me.summary[key];
    // A replica without a summary (stopped, or blown up) still has its seed and list count.
    if (!j.contains("seed")) {
      if (me.scene.is_silo) j["seed"] = me.scene.silo.seed;
      for (const std::string& o : me.overrides)
        if (o.rfind("protocol.seed=", 0) == 0) j["seed"] = std::stoll(o.substr(14));
    }
    if (!j.contains("neighbour_rebuilds") && me.dev)
      j["neighbour_rebuilds"] = sim.rebuild_count(me.dev->replica());
    listed.push_back(j);
  }
  const double w = wall();
  nlohmann::json e{{"silodem_version", SILODEM_VERSION},
                   {"replicas", n},
                   {"complete", complete},
                   {"backend", Runtime::backend()},
                   {"precision", Runtime::precision()},
                   {"host_instruction_set", Runtime::host_instruction_set()},
                   {"steps", sim.ensemble_step_count()},
                   {"wall_seconds", w},
                   {"compute_seconds", compute_seconds},
                   {"particle_steps", psteps},
                   {"particle_steps_per_second", psteps / std::max(compute_seconds, 1e-12)},
                   {"late_rebuilds", sim.late_rebuild_count()},
                   {"host", host_accounting()},
                   {"members", listed}};
  if (!failure.empty()) e["stop_reason"] = failure;
  e["replicas_blown_up"] = blown_up_count(m);
  if (stopping)
    e["stop_reason"] = failed_members.empty()
                           ? "stopped with a checkpoint of every unfinished replica"
                           : "stopped; the replicas that failed have no new checkpoint";
  for (const std::string& rec : records) write_json_atomically(rec, e);
  if (!failure.empty()) {
    std::fprintf(stderr, "silodem: ensemble failed: %s\n", failure.c_str());
    return 1;
  }
  if (stopping) {
    // One record: `run --replicas`'s directory, which `resume` continues as an ensemble. One
    // per member (`silodem ensemble DIR...`): the same command again; `resume` of one of them
    // would run that one alone.
    std::string continue_command =
        "silodem resume " + fs::path(records.front()).parent_path().string();
    if (records.size() > 1) {
      continue_command = "silodem ensemble";
      for (const std::string& rec : records)
        continue_command += " " + fs::path(rec).parent_path().string();
    }
    std::string failed;
    for (int k : failed_members) {
      failed += fmt::format(" {}", k);
      std::fprintf(stderr, "silodem: replica %d failed: %s\n", k, m[k].error.c_str());
    }
    std::fprintf(stderr, "silodem: ensemble %s at step %ld; %s; continue with: %s\n",
                 stop_signal ? fmt::format("interrupted (signal {})", stop_signal).c_str()
                             : "stopped as asked",
                 sim.ensemble_step_count(),
                 failed_members.empty()
                     ? "every unfinished replica has its checkpoint"
                     : fmt::format("replicas{} failed (above) and continue from their last "
                                   "checkpoint, or from the start if they had none; the other "
                                   "unfinished replicas have theirs",
                                   failed)
                           .c_str(),
                 continue_command.c_str());
    if (!failed_members.empty()) return 1;
    return stop_signal ? 128 + stop_signal : (blown_up_count(m) > 0 ? kExitBlowUp : 0);
  }
  if (!quiet) {
    for (int k = 0; k < n; ++k) {
      const nlohmann::json& j = listed[k];
      std::fprintf(stderr, "  replica %3d  <s> = %s%s%s\n", k,
                   j.contains("mean_avalanche")
                       ? fmt::format("{} ({} avalanches)",
                                     mean_with_error(number_or_nan(j, "mean_avalanche"),
                                                     number_or_nan(j, "stderr_avalanche"),
                                                     j["n_avalanches"].get<long>()),
                                     j["n_avalanches"].get<long>())
                             .c_str()
                       : "-",
                   j.contains("stop_reason")
                       ? ("  stopped: " + j["stop_reason"].get<std::string>()).c_str()
                       : "",
                   j.contains("unsettled") ? "  (opened unsettled: protocol.settle_timeout)" : "");
    }
    std::fprintf(stderr,
                 "silodem: %zu replicas, %ld steps in %.4g s wall (%.3g particle-steps/s over the "
                 "ensemble); %s\n",
                 live.size(), sim.ensemble_step_count(), w,
                 psteps / std::max(compute_seconds, 1e-12), records.front().c_str());
  } else {
    // Quiet drops the progress, not why a replica stopped short.
    for (int k = 0; k < n; ++k)
      if (listed[k].contains("stop_reason"))
        std::fprintf(stderr, "silodem: replica %d stopped early: %s\n", k,
                     listed[k]["stop_reason"].get<std::string>().c_str());
  }
  return exit_code;
}

int resume_silo_ensemble(const std::string& dir, const SiloRunOptions& options) {
  const fs::path record = fs::path(dir) / "ensemble.json";
  const nlohmann::json e = read_json_file(record);
  std::vector<EnsembleMember> members;
  for (const nlohmann::json& j : e.at("members")) {
    EnsembleMember mb;
    mb.dir = j.at("dir").get<std::string>();
    const fs::path here = fs::path(dir) / fs::path(mb.dir).filename();
    if (fs::exists(here)) mb.dir = here.string();  // the ensemble directory was moved
    mb.overrides = j.value("overrides", std::vector<std::string>{});
    const fs::path scene = fs::path(mb.dir) / "scene.toml";
    if (!fs::exists(fs::path(mb.dir) / "summary.json") &&
        !fs::exists(fs::path(mb.dir) / "checkpoint.h5")) {
      if (!fs::exists(scene))
        throw std::invalid_argument(mb.dir + " has neither a checkpoint nor a scene.toml");
      mb.scene = load_scene(scene.string());
    }
    members.push_back(std::move(mb));
  }
  return run_silo_ensemble(members, {record.string()}, options, true);
}

}  // namespace silodem
