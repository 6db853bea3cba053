#include "host/silo_run.hpp"

#include <algorithm>
#include <atomic>
#include <chrono>
#include <cmath>
#include <csignal>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <memory>
#include <sstream>
#include <unordered_map>

#include <fmt/core.h>

#include "host/checkpoint.hpp"
#include "host/output.hpp"
#include "host/protocol.hpp"
#include "host/silo_device.hpp"
#include "host/timestep.hpp"
#include "kernels/simulation.hpp"

namespace silodem {

namespace fs = std::filesystem;
using Clock = std::chrono::steady_clock;

namespace {

std::atomic<int> g_signal{0};
extern "C" void on_signal(int s) {
  g_signal = s;
}

}  // namespace

SiloGroups silo_groups(const Scene& scene) {
  const SiloGeometry& g = scene.silo.geometry;
  const Material& m = scene.system.grain_material;
  const double d = g.grain_diameter;
  constexpr double kPi = 3.14159265358979323846;
  SiloGroups out;
  out.pi2 = g.orifice_diameter / d;
  out.pi3 = m.density * g.gravity * d / m.youngs_modulus;
  out.weight_energy = static_cast<double>(scene.silo.protocol.grain_count) * m.density * kPi * d *
                      d * d / 6.0 * g.gravity * d;
  return out;
}

PreparedSilo prepare_silo(const Scene& scene) {
  PreparedSilo p;
  p.system = scene.system;
  const SiloGeometry& g = scene.silo.geometry;
  // The time scales of one grain in this silo: free fall from the lid is the fastest impact.
  SystemSpec probe = scene.system;
  GrainSpec grain;
  grain.diameter = g.grain_diameter;
  grain.position = {0, 0, g.height - g.grain_diameter};
  grain.velocity = {0, 0, -scene.silo.fill_velocity};
  probe.grains = {grain};
  // The fill may run under a gravity of its own: the fall is as fast as the stronger of the two.
  const double fill_g = scene.silo.protocol.fill_gravity;
  if (fill_g > std::sqrt(probe.gravity[0] * probe.gravity[0] + probe.gravity[1] * probe.gravity[1] +
                         probe.gravity[2] * probe.gravity[2]))
    probe.gravity = {0, 0, -fill_g};
  p.timestep = resolve_timestep(probe, scene.run.timestep, scene.run.force_timestep,
                                timestep_policy(scene.run));
  p.system.timestep = p.timestep.timestep;
  const ProtocolParams& pp = scene.silo.protocol;
  for (const auto& [key, seconds] : {std::pair<const char*, double>{"protocol.t_wait", pp.t_wait},
                                     {"protocol.t_pert", pp.t_pert},
                                     {"protocol.t_relax", pp.t_relax},
                                     {"protocol.settle_max_time", pp.settle_max_time},
                                     {"protocol.fill_interval", pp.fill_interval},
                                     {"protocol.fill_max_time", pp.fill_max_time},
                                     {"protocol.max_avalanche_time", pp.max_avalanche_time},
                                     {"protocol.check_interval", pp.check_interval}})
    require_step_count(key, seconds, p.timestep.timestep);
  // Rounding each wait up to the grid must stay a small change of the protocol.
  const double shortest = std::min({pp.t_wait, pp.t_pert, pp.t_relax});
  const double grid = static_cast<double>(pp.align_steps) * p.timestep.timestep;
  if (pp.align_steps > 1 && grid > 0.1 * shortest)
    throw std::invalid_argument(fmt::format(
        "protocol.align_steps = {} is {:.3g} s at the time step of {:.3g} s; at most a tenth of "
        "the shortest of t_wait, t_pert and t_relax ({:.3g} s) is allowed: {} steps here",
        pp.align_steps, grid, p.timestep.timestep, shortest,
        std::max(1L, static_cast<long>(0.1 * shortest / p.timestep.timestep))));
  p.system.skin = scene.run.skin * g.grain_diameter;
  p.system.rebuild_every = scene.run.rebuild_every;
  p.system.list_check_max_interval = scene.run.list_check_max_interval;
  p.system.device_block = scene.run.device_block;
  p.system.gather_lanes = scene.run.gather_lanes;
  p.system.drift_fusion = scene.run.drift_fusion;
  return p;
}

namespace {

std::string avalanches_csv(const std::vector<Avalanche>& all) {
  std::string s =
      "index,size,t_start,t_clog,duration,flow_rate,counted,perturb_max_overlap_r,"
      "perturb_max_force_weights,perturb_mean_rise_m\n";
  for (const Avalanche& a : all) {
    s += fmt::format("{},{},{:.17g},{:.17g},{:.17g},{:.17g},{}", a.index, a.size, a.t_start,
                     a.t_clog, a.duration, a.flow_rate, a.counted ? "true" : "false");
    // Blank where no perturbation came before (the first avalanche).
    const PerturbationRecord& p = a.perturbation;
    s += p.measured ? fmt::format(",{:.17g},{:.17g},{:.17g}\n", p.max_overlap_r,
                                  p.max_force_weights, p.mean_rise_m)
                    : std::string(",,,\n");
  }
  return s;
}

}  // namespace

void reconcile_run_scene(const std::string& dir, const Scene& checkpoint_scene) {
  const fs::path file = fs::path(dir) / "scene.toml";
  std::error_code ec;
  // The run was read from this very file (silodem run DIR/scene.toml --out DIR): it is the
  // user's input, which a run never writes over (with --set it differs from the checkpoint).
  const bool own_input = fs::exists(file, ec) && fs::exists(checkpoint_scene.source, ec) &&
                         fs::equivalent(file, checkpoint_scene.source, ec);
  if (fs::exists(file, ec)) {
    std::vector<std::string> keys;
    try {
      std::ifstream in(file);
      std::stringstream text;
      text << in.rdbuf();
      // Resolved as the run resolved its own: paths inside made absolute from the same base.
      keys = differing_scene_keys(
          parse_scene(text.str(), file.string(), fs::absolute(dir).lexically_normal().string())
              .resolved_toml,
          checkpoint_scene.resolved_toml);
    } catch (const std::invalid_argument& e) {
      keys = {fmt::format("(the whole file: {})", e.what())};
    }
    if (keys.empty()) return;
    std::string listed;
    for (size_t k = 0; k < keys.size() && k < 6; ++k) listed += (k ? ", " : "") + keys[k];
    if (keys.size() > 6) listed += fmt::format(" and {} more", keys.size() - 6);
    if (own_input) {
      std::fprintf(stderr,
                   "silodem: note: %s, the file this run was read from, differs from the scene "
                   "in its checkpoint (in %s: --set, or an edit since); the resume goes on with "
                   "the checkpoint's scene and leaves the file as it is\n",
                   file.c_str(), listed.c_str());
      return;
    }
    std::fprintf(stderr,
                 "silodem: warning: %s is not the scene of the checkpoint in %s (it differs in "
                 "%s): the resume goes on with the checkpoint's scene, written to %s; the file "
                 "found there is kept as %s.replaced\n",
                 file.c_str(), dir.c_str(), listed.c_str(), file.c_str(), file.c_str());
    fs::rename(file, fs::path(file.string() + ".replaced"));
  }
  write_text_atomically(file.string(), checkpoint_scene.resolved_toml);
}

void write_avalanches_so_far(const std::string& dir, const Protocol& proto) {
  write_text_atomically((fs::path(dir) / "avalanches.csv").string(),
                        avalanches_csv(proto.avalanches()));
}

namespace {

struct DriverClock {
  double wall_before = 0;  // wall seconds of earlier sessions of this run (resume)
  long resumed_from_step = 0;
  Clock::time_point start = Clock::now();
  double wall() const {
    return wall_before + std::chrono::duration<double>(Clock::now() - start).count();
  }
};

}  // namespace

void save_silo_checkpoint(const std::string& dir, const Scene& scene, const Simulation& sim,
                          const SiloDevice& dev, const Protocol& proto, double wall_seconds) {
  Checkpoint c;
  c.scene_toml = scene.resolved_toml;
  c.scene_source = scene.source;
  c.meta["protocol"] = proto.save();
  c.meta["device"] = dev.save();
  c.meta["driver"] = {{"wall_seconds", wall_seconds}};
  c.engine = sim.save_state(dev.replica());
  write_checkpoint((fs::path(dir) / "checkpoint.h5").string(), c);
  // The same avalanches readable without the checkpoint.
  write_avalanches_so_far(dir, proto);
}

nlohmann::json write_silo_outputs(const std::string& dir, const Scene& scene,
                                  const PreparedSilo& prep, const Simulation& sim,
                                  const SiloDevice& dev, const Protocol& proto,
                                  SnapshotWriter& writer, const std::string& error, double wall,
                                  double compute_seconds, double particle_steps,
                                  long resumed_from_step) {
  const SiloGeometry& g = scene.silo.geometry;
  const SiloGroups groups = silo_groups(scene);
  const int r = dev.replica();
  // The avalanche list first: small, and the result; a disk that fills up on the large
  // snapshot below must not take it along.
  write_text_atomically((fs::path(dir) / "avalanches.csv").string(),
                        avalanches_csv(proto.avalanches()));
  // The final state, unless the run ended at a clog whose snapshot (with its contacts) was
  // just written at this very step.
  if (writer.last_step() != sim.step_count(r)) writer.write(sim.snapshot(r));
  const AvalancheStatistics st = statistics(proto.avalanches());
  const auto times = proto.state_time();
  nlohmann::json state_time;
  for (int k = 0; k < kProtocolStates; ++k)
    if (static_cast<ProtocolState>(k) != ProtocolState::done)
      state_time[state_name(static_cast<ProtocolState>(k))] = times[k];
  nlohmann::json j =
      engine_summary(scene, sim, prep.timestep, wall, compute_seconds, particle_steps, r);
  j["complete"] = error.empty();
  if (!error.empty()) j["stop_reason"] = error;
  j["host_fraction"] = wall > 0 ? std::max(0.0, 1.0 - compute_seconds / wall) : 0.0;
  j["simulated_seconds_per_wall_second"] = sim.time(r) / std::max(wall, 1e-12);
  j["pi2"] = groups.pi2;
  j["pi3"] = groups.pi3;
  j["orifice_diameter"] = g.orifice_diameter;
  j["grain_diameter"] = g.grain_diameter;
  j["gravity"] = g.gravity;
  j["mean_avalanche"] = st.mean;
  j["std_avalanche"] = st.std;
  j["stderr_avalanche"] = st.stderr_;
  j["n_avalanches"] = st.n;
  j["avalanches_recorded"] = proto.avalanches().size();
  j["first_avalanche_counted"] = scene.silo.protocol.count_first;
  j["mean_flow_rate"] = st.mean_flow_rate;
  j["state_time"] = state_time;
  j["t_wait"] = scene.silo.protocol.t_wait;
  j["t_pert"] = scene.silo.protocol.t_pert;
  j["t_relax"] = scene.silo.protocol.t_relax;
  j["perturb_drive"] = perturb_drive_name(scene.silo.perturb_drive);
  j["perturb_max_force"] = scene.silo.perturb_max_force;
  j["perturb_max_overlap"] = scene.silo.perturb_max_overlap;
  j["perturb_pull_weights"] = scene.silo.perturb_pull();
  j["align_steps"] = scene.silo.protocol.align_steps;
  j["early_clog_kinetic_energy"] = scene.silo.protocol.early_clog_kinetic_energy;
  j["early_clogs"] = proto.early_clogs();
  j["settle_timeout"] = scene.silo.protocol.settle_open_at_cap ? "open" : "stop";
  // The threshold in J, and over N m g d: what it means at this gravity.
  j["settle_kinetic_energy"] = scene.silo.protocol.settle_kinetic_energy;
  j["settle_kinetic_energy_per_weight"] =
      scene.silo.protocol.settle_kinetic_energy / groups.weight_energy;
  // Settled: the settle ended below settle_kinetic_energy (not a run stopped before that).
  const double settle_end = proto.settle_end_kinetic_energy();
  j["settled"] = (settle_end >= 0 || std::isnan(settle_end)) && proto.unsettled().empty();
  if (!proto.unsettled().empty()) j["unsettled"] = proto.unsettled();
  if (settle_end >= 0) j["settle_end_kinetic_energy"] = settle_end;
  j["reinjected"] = dev.reinjected();
  if (resumed_from_step > 0) j["resumed_from_step"] = resumed_from_step;
  j["seed"] = scene.silo.seed;
  j["outputs"] = {{"avalanches", "avalanches.csv"},
                  {"particles", "particles.h5"},
                  {"xdmf", "particles.xdmf"},
                  {"scene", "scene.toml"}};
  write_json_atomically((fs::path(dir) / "summary.json").string(), j);
  return j;
}

namespace {

int drive(const Scene& scene, const PreparedSilo& prep, Simulation& sim, SiloDevice& dev,
          Protocol& proto, const SiloRunOptions& options, DriverClock& clock, bool resumed) {
  const std::string& dir = options.base.out_dir;
  fs::create_directories(dir);
  const fs::path summary_path = fs::path(dir) / "summary.json";
  fs::remove(summary_path);
  // What an earlier run left in this directory must not pass for this one's: `resume` would
  // continue the old checkpoint, and a sweep reads blowup.json as this run's failure.
  for (const char* stale : {"blowup.json", "blowup.h5", "blowup.xdmf"})
    fs::remove(fs::path(dir) / stale);
  if (resumed && !fs::exists(fs::path(dir) / "particles.h5"))
    std::fprintf(stderr,
                 "silodem: warning: %s/particles.h5 is missing: the snapshot series starts anew "
                 "at the checkpoint's step %ld (the snapshots before it are gone)\n",
                 dir.c_str(), clock.resumed_from_step);
  if (!resumed) {
    // A fresh run (into a new directory, or one given --overwrite): an ensemble's record left
    // there would make `resume DIR` continue that ensemble instead of this run.
    for (const char* stale : {"checkpoint.h5", "avalanches.csv", "ensemble.json", "progress.json"})
      fs::remove(fs::path(dir) / stale);
  }
  if (!resumed) write_run_scene(dir, scene.source, scene.resolved_toml);
  SnapshotWriter writer(dir, "particles", resumed, clock.resumed_from_step);
  dev.set_writer(&writer);
  std::signal(SIGINT, on_signal);
  std::signal(SIGTERM, on_signal);
  const SiloGroups groups = silo_groups(scene);
  const double settle_energy = scene.silo.protocol.settle_kinetic_energy;
  const bool quiet = options.base.quiet;
  const bool json_progress = options.base.progress == ProgressFormat::json;
  if (!quiet && !json_progress)
    std::fprintf(stderr,
                 "silodem: %s, %ld grains, D/d = %.3g, Pi3 = %.3g, dt = %.4g s (%.3g Rayleigh "
                 "times), settle below %.3g J (%.3g N m g d), %ld avalanches, backend %s%s\n",
                 scene.kind.c_str(), scene.silo.protocol.grain_count, groups.pi2, groups.pi3,
                 prep.timestep.timestep, prep.timestep.timestep / prep.timestep.rayleigh_time,
                 settle_energy, settle_energy / groups.weight_energy,
                 scene.silo.protocol.avalanches, Runtime::backend().c_str(),
                 resumed ? " (resumed)" : "");

  auto last_report = Clock::now() - std::chrono::hours(1);
  auto last_checkpoint = Clock::now();
  const double wall_at_start = clock.wall();
  const long counted_at_start = proto.counted();
  ProtocolState last_state = proto.state();
  std::string error;
  int exit_code = 0;
  bool more = true;
  // A write that fails on the way (a clog snapshot on a full disk, say) ends the run; the
  // avalanches so far are kept first, where they still fit.
  try {
    while (more) {
      try {
        more = proto.advance();
      } catch (const ProtocolError& e) {
        error = e.what();
        more = false;
      } catch (const BlowUpError& e) {
        write_avalanches_so_far(dir, proto);
        return report_blow_up(dir, sim, e, proto.counted());
      }
      if (last_state == ProtocolState::settle && proto.state() == ProtocolState::flow) {
        writer.write(sim.snapshot());  // the settled pile, orifice just opened
        if (!proto.unsettled().empty())
          std::fprintf(stderr,
                       "silodem: warning: settle: %s. The orifice opens anyway "
                       "(protocol.settle_timeout = \"open\"); summary.json records settled = "
                       "false\n",
                       proto.unsettled().c_str());
      }
      last_state = proto.state();
      const auto now = Clock::now();
      if (!quiet && (std::chrono::duration<double>(now - last_report).count() >=
                         options.base.progress_interval ||
                     !more)) {
        last_report = now;
        const AvalancheStatistics st = statistics(proto.avalanches());
        const double rate = dev.particle_steps() / std::max(dev.compute_seconds(), 1e-12);
        const long done = proto.counted() - counted_at_start;
        const double per = done > 0 ? (clock.wall() - wall_at_start) / done : NAN;
        const double eta = per * (scene.silo.protocol.avalanches - proto.counted());
        if (json_progress) {
          nlohmann::json p{{"state", state_name(proto.state())},
                           {"avalanches", proto.counted()},
                           {"avalanches_target", scene.silo.protocol.avalanches},
                           {"mean_avalanche", st.mean},
                           {"stderr_avalanche", st.stderr_},
                           {"simulated_time", sim.time()},
                           {"particle_steps_per_second", rate},
                           {"eta_seconds", std::isfinite(eta) ? eta : -1.0}};
          std::fprintf(stderr, "%s\n", p.dump().c_str());
        } else {
          const bool before =
              proto.state() == ProtocolState::fill || proto.state() == ProtocolState::settle;
          const std::string what =
              before ? fmt::format(
                           "grains {}/{}  kinetic energy {:.3g} J (settled below {:.3g} J, "
                           "{:.3g} N m g d)",
                           sim.grain_count(), scene.silo.protocol.grain_count, sim.kinetic_energy(),
                           settle_energy, settle_energy / groups.weight_energy)
                     : fmt::format("avalanches {}/{}  <s> = {}", proto.counted(),
                                   scene.silo.protocol.avalanches,
                                   st.n > 0 ? mean_with_error(st.mean, st.stderr_, st.n)
                                            : std::string("-"));
          std::fprintf(stderr, "  %-7s %s  t = %.4g s  %.3g particle-steps/s  ETA %s\n",
                       state_name(proto.state()), what.c_str(), sim.time(), rate,
                       format_duration(eta).c_str());
        }
      }
      if (!more) break;
      if (g_signal != 0) {
        save_silo_checkpoint(dir, scene, sim, dev, proto, clock.wall());
        const int sig = g_signal;
        std::fprintf(stderr,
                     "silodem: interrupted (signal %d) at t = %.6g s; checkpoint written to %s; "
                     "continue with: silodem resume %s\n",
                     sig, sim.time(), (fs::path(dir) / "checkpoint.h5").c_str(), dir.c_str());
        return 128 + sig;
      }
      if (options.checkpoint_every > 0 &&
          std::chrono::duration<double>(now - last_checkpoint).count() >=
              options.checkpoint_every) {
        save_silo_checkpoint(dir, scene, sim, dev, proto, clock.wall());
        last_checkpoint = Clock::now();
      }
      if (options.stop_after_steps > 0 && sim.step_count() >= options.stop_after_steps) {
        save_silo_checkpoint(dir, scene, sim, dev, proto, clock.wall());
        if (!quiet)
          std::fprintf(
              stderr,
              "silodem: stopped after step %ld as asked; continue with: silodem resume %s\n",
              sim.step_count(), dir.c_str());
        return 0;
      }
    }
  } catch (const std::runtime_error&) {
    try {
      write_avalanches_so_far(dir, proto);
    } catch (const std::exception&) {
    }
    throw;
  }
  if (error.empty() && !proto.stop_reason().empty()) error = proto.stop_reason();
  if (!error.empty()) exit_code = 3;

  const double wall = clock.wall();
  const nlohmann::json j =
      write_silo_outputs(dir, scene, prep, sim, dev, proto, writer, error, wall,
                         dev.compute_seconds(), dev.particle_steps(), clock.resumed_from_step);
  // Finished: nothing left to resume.
  fs::remove(fs::path(dir) / "checkpoint.h5");
  const AvalancheStatistics st = statistics(proto.avalanches());
  if (!quiet) {
    if (st.n == 0)  // stopped before the first counted avalanche: no mean; the reason follows
      std::fprintf(stderr, "silodem: no avalanche counted\n");
    else
      std::fprintf(stderr,
                   "silodem: %ld avalanches (first %s): <s> = %s%s, flow rate %.4g grains/s\n",
                   st.n, scene.silo.protocol.count_first ? "counted" : "not counted",
                   mean_with_error(st.mean, st.stderr_, st.n).c_str(),
                   std::isfinite(st.std) ? fmt::format(" (std {:.3g})", st.std).c_str() : "",
                   st.mean_flow_rate);
    std::fprintf(
        stderr, "silodem: %.4g s simulated in %.4g s wall (%.3g particle-steps/s); outputs in %s\n",
        sim.time(), wall, j["particle_steps_per_second"].get<double>(), dir.c_str());
  }
  // Also under --quiet: a run that stops short must say why, not only in summary.json.
  if (!error.empty()) std::fprintf(stderr, "silodem: stopped early: %s\n", error.c_str());
  return exit_code;
}

}  // namespace

int run_silo(const Scene& scene, const SiloRunOptions& options) {
  SiloSession run(scene);
  DriverClock clock;
  return drive(scene, run.prep, run.sim, run.dev, run.proto, options, clock, false);
}

int resume_silo(const std::string& dir, const SiloRunOptions& options) {
  const std::string path = (fs::path(dir) / "checkpoint.h5").string();
  if (!fs::exists(path))
    throw std::invalid_argument(
        fs::exists(fs::path(dir) / "summary.json")
            ? fmt::format("{} holds a finished run (summary.json) and no checkpoint.h5: nothing "
                          "to resume",
                          dir)
            : fmt::format("{} has no checkpoint.h5: a silo run writes one when interrupted "
                          "(SIGINT, SIGTERM, --stop-after-steps) or every --checkpoint-every "
                          "seconds",
                          dir));
  const Checkpoint c = read_checkpoint(path);
  const Scene scene = parse_scene(c.scene_toml, c.scene_source, dir);
  if (!scene.is_silo) throw std::invalid_argument(path + " is not a silo run");
  reconcile_run_scene(dir, scene);
  const PreparedSilo prep = prepare_silo(scene);
  Simulation sim(prep.system, c.engine);
  SiloDevice dev(sim, scene.silo);
  dev.restore(c.meta.at("device"));
  Protocol proto(scene.silo.protocol, dev);
  proto.restore(c.meta.at("protocol"));
  DriverClock clock;
  clock.wall_before = c.meta.at("driver").at("wall_seconds");
  clock.resumed_from_step = c.engine.steps;
  SiloRunOptions o = options;
  o.base.out_dir = dir;
  return drive(scene, prep, sim, dev, proto, o, clock, true);
}

}  // namespace silodem
