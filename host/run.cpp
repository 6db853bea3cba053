#include "host/run.hpp"

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <filesystem>

#include <fmt/core.h>
#include <nlohmann/json.hpp>

#include "host/output.hpp"
#include "host/timestep.hpp"
#include "kernels/simulation.hpp"

namespace silodem {

namespace fs = std::filesystem;
using Clock = std::chrono::steady_clock;

PreparedRun prepare_run(const Scene& scene) {
  PreparedRun r;
  r.scene = scene;
  SystemSpec& sys = r.scene.system;
  r.timestep = resolve_timestep(sys, scene.run.timestep, scene.run.force_timestep,
                                timestep_policy(scene.run));
  sys.timestep = r.timestep.timestep;
  require_step_count("run.duration", scene.run.duration, sys.timestep);
  double d_max = 0;
  for (const GrainSpec& g : sys.grains) d_max = std::max(d_max, g.diameter);
  sys.skin = scene.run.skin * d_max;
  sys.rebuild_every = scene.run.rebuild_every;
  sys.list_check_max_interval = scene.run.list_check_max_interval;
  sys.device_block = scene.run.device_block;
  sys.gather_lanes = scene.run.gather_lanes;
  sys.drift_fusion = scene.run.drift_fusion;
  return r;
}

nlohmann::json engine_summary(const Scene& scene, const Simulation& sim, const TimestepReport& ts,
                              double wall_seconds, double compute_seconds, double particle_steps,
                              int replica) {
  nlohmann::json j;
  j["silodem_version"] = SILODEM_VERSION;
  j["scene"] = scene.source;
  j["kind"] = scene.kind;
  j["backend"] = Runtime::backend();
  j["precision"] = Runtime::precision();
  j["host_instruction_set"] = Runtime::host_instruction_set();
  j["concurrency"] = Runtime::concurrency();
  j["grains"] = sim.grain_count(replica);
  j["steps"] = sim.step_count(replica);
  j["simulated_time"] = sim.time(replica);
  j["wall_seconds"] = wall_seconds;
  j["compute_seconds"] = compute_seconds;
  j["particle_steps_per_second"] = particle_steps / std::max(compute_seconds, 1e-12);
  j["timestep"] = ts.timestep;
  j["timestep_auto"] = ts.automatic;
  j["timestep_forced"] = ts.forced;
  j["timestep_source"] = ts.source;
  j["rayleigh_time"] = ts.rayleigh_time;
  j["timestep_over_rayleigh"] = ts.timestep / ts.rayleigh_time;
  j["hertz_time"] = ts.hertz_time;
  j["neighbour_rebuilds"] = sim.rebuild_count(replica);
  j["device_block"] = sim.device_block();
  j["gather_lanes"] = sim.gather_lanes();
  j["kick_drift"] = sim.kick_drift();
  j["kick_drift_fused"] = sim.kick_drift_fused();  // at the end of the run
  // Steps that ran on a list past half its skin (of the whole ensemble): 0 unless grains
  // accelerated beyond the look-ahead of the displacement watch (README, Neighbour list).
  j["late_rebuilds"] = sim.late_rebuild_count();
  if (sim.late_rebuild_count() > 0 && replica == 0)  // once for an ensemble
    std::fprintf(stderr,
                 "silodem: warning: %ld look(s) at the neighbour list found a step that ran on a "
                 "list past half its skin; contacts may have been missed (late_rebuilds in "
                 "summary.json)\n",
                 sim.late_rebuild_count());
  if (sim.replica_count() > 1) {
    j["replica"] = replica;
    j["replicas"] = sim.replica_count();
  }
  return j;
}

std::string format_duration(double s) {
  if (!std::isfinite(s) || s < 0) return "?";
  if (s < 90) return fmt::format("{:.0f} s", s);
  if (s < 5400) return fmt::format("{:.1f} min", s / 60);
  return fmt::format("{:.1f} h", s / 3600);
}

namespace {
// blowup.h5 + .xdmf with the state and contacts, then blowup.json (last: the sweep takes it as
// the sign of a run that failed for good).
// An ensemble's replica also names its replica.
void write_blow_up(const std::string& dir, const ReplicaFailure& f, bool of_ensemble,
                   long avalanches_counted) {
  SnapshotWriter writer(dir, "blowup");
  writer.write(f.state, &f.contacts);
  nlohmann::json info{{"cause", to_string(f.cause)},
                      {"step", f.step},
                      {"time", f.time},
                      {"grain_ids", f.ids},
                      {"message", f.message}};
  if (of_ensemble) info["replica"] = f.replica;
  if (avalanches_counted >= 0) info["avalanches_counted"] = avalanches_counted;
  write_json_atomically((fs::path(dir) / "blowup.json").string(), info);
}
}  // namespace

ReplicaFailure failure_of(const Simulation& sim, const BlowUpError& e) {
  const int r = e.replica;
  return {r, e.cause, e.step, e.time, e.ids, e.what(), sim.snapshot(r), sim.contacts(r)};
}

void report_replica_blow_up(const std::string& dir, const ReplicaFailure& f, bool quiet,
                            long avalanches_counted) {
  write_blow_up(dir, f, true, avalanches_counted);
  if (!quiet)
    std::fprintf(stderr,
                 "silodem: %s.\nIts state at that step is in %s/blowup.h5; the other replicas go "
                 "on.\n",
                 f.message.c_str(), dir.c_str());
}

int report_blow_up(const std::string& dir, const Simulation& sim, const BlowUpError& e,
                   long avalanches_counted) {
  write_blow_up(dir, failure_of(sim, e), false, avalanches_counted);
  std::fprintf(stderr,
               "silodem: stopped: %s.\nThe state at step %ld is in %s (open %s in ParaView); "
               "details in %s.\n",
               e.what(), e.step, (fs::path(dir) / "blowup.h5").c_str(),
               (fs::path(dir) / "blowup.xdmf").c_str(), (fs::path(dir) / "blowup.json").c_str());
  return kExitBlowUp;
}

int run_particles(const PreparedRun& run, const RunOptions& options) {
  const SystemSpec& sys = run.scene.system;
  const auto t_start = Clock::now();
  // Build the engine first: overlaps and geometry errors surface before any file exists.
  Simulation sim(sys);
  const long total_steps = std::max(
      1L, static_cast<long>(std::ceil(run.scene.run.duration / run.timestep.timestep - 1e-9)));
  // Snapshot k is taken at the first step at or after k * snapshot_every; the last state
  // is always written.
  const double every = run.scene.output.snapshot_every;
  auto snapshot_step = [&](long k) {
    return every > 0
               ? std::min(total_steps,
                          static_cast<long>(std::ceil(k * every / run.timestep.timestep - 1e-9)))
               : total_steps;
  };
  long next_snapshot_index = 1;

  fs::create_directories(options.out_dir);
  const fs::path summary_path = fs::path(options.out_dir) / "summary.json";
  fs::remove(summary_path);  // a stale summary must not make a half-done run look complete
  write_run_scene(options.out_dir, run.scene.source, run.scene.resolved_toml);
  SnapshotWriter writer(options.out_dir);
  writer.write(sim.snapshot());

  if (!options.quiet && options.progress == ProgressFormat::text)
    std::fprintf(stderr,
                 "silodem: %d grains, %ld steps of %.4g s (%.3g x Rayleigh time%s), backend %s\n",
                 sim.grain_count(), total_steps, run.timestep.timestep,
                 run.timestep.timestep / run.timestep.rayleigh_time,
                 run.timestep.automatic ? ", auto" : "", Runtime::backend().c_str());

  double compute_seconds = 0;
  long steps_per_chunk = 100;
  auto last_report = Clock::now();
  while (sim.step_count() < total_steps) {
    const long done = sim.step_count();
    const long next_snapshot = snapshot_step(next_snapshot_index);
    // Chunks of about a progress interval keep the terminal alive on long runs.
    const long chunk = std::min({next_snapshot - done, total_steps - done, steps_per_chunk});
    const auto c0 = Clock::now();
    try {
      sim.advance(chunk);
    } catch (const BlowUpError& e) {
      writer.write(sim.snapshot());
      return report_blow_up(options.out_dir, sim, e);
    }
    const double dt_wall = std::chrono::duration<double>(Clock::now() - c0).count();
    compute_seconds += dt_wall;
    if (dt_wall > 0)
      steps_per_chunk = std::max(
          1L, static_cast<long>(chunk * std::min(10.0, options.progress_interval / dt_wall)));
    if (sim.step_count() == next_snapshot) {
      writer.write(sim.snapshot());
      while (snapshot_step(next_snapshot_index) <= sim.step_count() &&
             sim.step_count() < total_steps)
        ++next_snapshot_index;
    }
    const auto now = Clock::now();
    if (!options.quiet &&
        (std::chrono::duration<double>(now - last_report).count() >= options.progress_interval ||
         sim.step_count() == total_steps)) {
      last_report = now;
      const double rate = sim.grain_count() * static_cast<double>(sim.step_count()) /
                          std::max(compute_seconds, 1e-12);
      const double eta = compute_seconds / sim.step_count() * (total_steps - sim.step_count());
      if (options.progress == ProgressFormat::json) {
        nlohmann::json p{{"state", "run"},
                         {"step", sim.step_count()},
                         {"steps", total_steps},
                         {"simulated_time", sim.time()},
                         {"particle_steps_per_second", rate},
                         {"eta_seconds", eta}};
        std::fprintf(stderr, "%s\n", p.dump().c_str());
      } else {
        std::fprintf(stderr, "  t = %.4g s of %.4g (%5.1f %%)  %.3g particle-steps/s  ETA %s\n",
                     sim.time(), total_steps * run.timestep.timestep,
                     100.0 * sim.step_count() / total_steps, rate, format_duration(eta).c_str());
      }
    }
  }
  const double wall = std::chrono::duration<double>(Clock::now() - t_start).count();
  const EnergyReport e = sim.energy();
  const Vec3d p = sim.momentum();
  nlohmann::json j = engine_summary(run.scene, sim, run.timestep, wall, compute_seconds,
                                    sim.grain_count() * static_cast<double>(sim.step_count()));
  j["complete"] = true;
  j["timestep_limit"] = run.timestep.limit;
  j["impact_speed"] = run.timestep.impact_speed;
  j["skin"] = sys.skin;
  j["snapshots"] = writer.count();
  j["energy"] = {{"translational", e.translational},
                 {"rotational", e.rotational},
                 {"elastic", e.elastic},
                 {"gravitational", e.gravitational},
                 {"total", e.total()}};
  j["momentum"] = p;
  j["outputs"] = {
      {"particles", "particles.h5"}, {"xdmf", "particles.xdmf"}, {"scene", "scene.toml"}};
  write_json_atomically(summary_path.string(), j);
  if (!options.quiet)
    std::fprintf(stderr, "silodem: done in %.3g s wall, %.3g particle-steps/s; outputs in %s\n",
                 wall, j["particle_steps_per_second"].get<double>(), options.out_dir.c_str());
  return 0;
}

}  // namespace silodem
