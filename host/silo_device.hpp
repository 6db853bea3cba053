// The protocol's view of the engine (ProtocolDevice over Simulation): counters, insertion of
// grains, re-injection at the top, the perturbation.
#pragma once

#include <algorithm>
#include <chrono>
#include <cmath>
#include <functional>
#include <map>
#include <random>
#include <sstream>
#include <unordered_map>
#include <utility>

#include <fmt/core.h>
#include <nlohmann/json.hpp>

#include "host/motion.hpp"
#include "host/output.hpp"
#include "host/protocol.hpp"
#include "host/scene.hpp"
#include "host/timestep.hpp"
#include "kernels/simulation.hpp"

namespace silodem {

// The protocol's view of the engine: counters, insertion, re-injection, perturbation. One
// replica of the engine (replica 0 of a single silo); in an ensemble, `stepper` advances the
// whole ensemble in step with the others (host/ensemble.hpp) instead of advancing it here.
class SiloDevice : public ProtocolDevice {
 public:
  using Stepper = std::function<void(long)>;
  SiloDevice(Simulation& sim, const SiloSpec& spec, int replica = 0, Stepper stepper = {})
      : sim_(sim), spec_(spec), rng_(spec.seed), replica_(replica), stepper_(std::move(stepper)) {}

  long step() const override { return sim_.step_count(replica_); }
  double timestep() const override { return sim_.timestep(replica_); }
  void advance(long n) override {
    if (stepper_) {
      stepper_(n);  // the ensemble counts its own compute time and particle steps
      return;
    }
    const auto t0 = std::chrono::steady_clock::now();
    sim_.advance(n);
    compute_seconds_ +=
        std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
    particle_steps_ += static_cast<double>(n) * sim_.grain_count();
  }
  SiloCounters counters() const override { return sim_.silo_counters(replica_); }
  double kinetic_energy() const override { return sim_.kinetic_energy(replica_); }
  long grain_count() const override { return sim_.grain_count(replica_); }
  int replica() const { return replica_; }

  long insert(long count) override {
    const GrainKinematics s = sim_.motion(replica_);
    const std::vector<Vec3d> spots =
        insertion_spots(spec_.geometry, s.position, static_cast<int>(count), rng_);
    std::vector<GrainSpec> grains;
    for (const Vec3d& p : spots) {
      GrainSpec g;
      g.id = next_id_++;
      g.diameter = spec_.geometry.grain_diameter;
      g.position = p;
      g.velocity = {0, 0, -spec_.fill_velocity};
      grains.push_back(g);
    }
    sim_.add_grains(grains, replica_);
    return static_cast<long>(grains.size());
  }

  void set_orifice_open(bool open) override { sim_.set_orifice_open(open, replica_); }
  void set_gravity(double g) override { sim_.set_gravity({0, 0, -g}, replica_); }

  std::string describe_kinetic_energy() const override {
    return silodem::describe_kinetic_energy(sim_.snapshot(replica_), sim_.contacts(replica_));
  }

  double orifice_kinetic_energy() const override {
    return sim_.kinetic_energy_in(region(), replica_);
  }

  void set_perturbation(bool active) override {
    PerturbationSpec p = region();
    p.active = active;
    if (active && !perturbing_) start_record();
    sim_.set_perturbation(p, replica_);
    if (!active && perturbing_) finish_record();
  }
  PerturbationRecord perturbation_record() const override { return record_; }

  // The region over the orifice that the perturbation drives and early clog confirmation
  // watches.
  PerturbationSpec region() const {
    const SiloGeometry& g = spec_.geometry;
    PerturbationSpec p;
    p.cylindrical = g.kind == SiloKind::cylindrical;
    p.center = {0, 0, 0};
    p.half_width = 0.5 * spec_.perturb_width;
    p.z_low = 0;
    p.z_high = spec_.perturb_height;
    p.vz = spec_.perturb_velocity;
    p.horizontal = 0.5 * spec_.perturb_velocity;
    p.seed = spec_.seed;
    p.drive = spec_.perturb_drive;
    p.max_force_weights = spec_.perturb_pull();
    return p;
  }

  void reinject() override {
    const std::vector<std::int64_t> ids = sim_.take_reinjected(replica_);
    if (ids.empty()) return;
    const GrainKinematics s = sim_.motion(replica_);
    const SiloGeometry& g = spec_.geometry;
    std::unordered_map<std::int64_t, size_t> where;
    for (size_t i = 0; i < s.id.size(); ++i) where[s.id[i]] = i;
    std::vector<Vec3d> taken;
    const double top = reinjection_height(g) - 4 * g.grain_diameter;
    for (const Vec3d& p : s.position)
      if (p[2] > top) taken.push_back(p);
    std::vector<GrainMove> moves;
    for (std::int64_t id : ids) {
      const size_t i = where.at(id);
      Vec3d spot;
      if (!reinjection_spot(g, s.position[i][0], s.position[i][1], taken, spot))
        // The run cannot go on as the protocol says; what it recorded so far is kept.
        throw ProtocolError(fmt::format(
            "no free spot at the top of the silo to re-inject grain {} at t = {} s: the pile "
            "reaches the re-injection height (raise scene.height or lower scene.grain_count)",
            id, s.time));
      taken.push_back(spot);
      // A grain the perturbation's record follows: its rise is its displacement, not the jump.
      if (perturbing_) jumps_[id] += spot[2] - s.position[i][2];
      // The grain keeps its velocity, as in the reference decks.
      moves.push_back({id, spot, s.velocity[i]});
    }
    sim_.relocate(moves, replica_);
    reinjected_ += static_cast<long>(moves.size());
    last_moves_ = moves;
  }

  void on_clog(const Avalanche&) override {
    if (spec_.snapshot_at_clog && writer_) {
      const std::vector<ContactRecord> c = sim_.contacts(replica_);
      writer_->write(sim_.snapshot(replica_), &c);
    }
  }

  void set_writer(SnapshotWriter* w) { writer_ = w; }
  // In an ensemble the driver counts compute time and particle steps; this records its count
  // for the checkpoint.
  void set_accounting(double compute_seconds, double particle_steps) {
    compute_seconds_ = compute_seconds;
    particle_steps_ = particle_steps;
  }
  double compute_seconds() const { return compute_seconds_; }
  double particle_steps() const { return particle_steps_; }
  long reinjected() const { return reinjected_; }
  // The grains the last re-injection placed, where it placed them.
  const std::vector<GrainMove>& last_moves() const { return last_moves_; }

  nlohmann::json save() const {
    std::ostringstream r;
    r << rng_;
    nlohmann::json j{{"rng", r.str()},
                     {"next_id", next_id_},
                     {"reinjected", reinjected_},
                     {"compute_seconds", compute_seconds_},
                     {"particle_steps", particle_steps_}};
    // A perturbation in progress: the grains its record follows (the peaks are the engine's).
    if (perturbing_) {
      nlohmann::json ids = nlohmann::json::array(), z = nlohmann::json::array(),
                     jumps = nlohmann::json::array();
      for (const auto& [id, z0] : start_z_) {
        ids.push_back(id);
        z.push_back(z0);
      }
      for (const auto& [id, dz] : jumps_) jumps.push_back({id, dz});
      j["perturbation"] = {{"ids", ids}, {"z", z}, {"jumps", jumps}};
    }
    return j;
  }
  void restore(const nlohmann::json& j) {
    std::istringstream r(j.at("rng").get<std::string>());
    r >> rng_;
    next_id_ = j.at("next_id");
    reinjected_ = j.at("reinjected");
    compute_seconds_ = j.at("compute_seconds");
    particle_steps_ = j.at("particle_steps");
    perturbing_ = j.contains("perturbation");
    start_z_.clear();
    jumps_.clear();
    if (perturbing_) {
      const auto& q = j.at("perturbation");
      const auto& ids = q.at("ids");
      const auto& z = q.at("z");
      for (size_t k = 0; k < ids.size(); ++k)
        start_z_.emplace_back(ids[k].get<std::int64_t>(), z[k].get<double>());
      for (const auto& e : q.at("jumps")) jumps_[e[0].get<std::int64_t>()] = e[1].get<double>();
    }
  }

 private:
  Simulation& sim_;
  const SiloSpec& spec_;
  std::mt19937_64 rng_;
  std::int64_t next_id_ = 0;
  long reinjected_ = 0;
  double compute_seconds_ = 0, particle_steps_ = 0;
  SnapshotWriter* writer_ = nullptr;
  std::vector<GrainMove> last_moves_;
  int replica_ = 0;
  Stepper stepper_;
  // The perturbation's record: while it runs, the grains in the region at its start (by id,
  // with their heights then) and the height each re-injection added to one of them.
  bool perturbing_ = false;
  std::vector<std::pair<std::int64_t, double>> start_z_;
  std::map<std::int64_t, double> jumps_;
  PerturbationRecord record_;

  // Once per perturbation, not per step: the peaks reset, one readback of the grains.
  void start_record() {
    sim_.reset_contact_peak(replica_);
    const GrainKinematics s = sim_.motion(replica_);
    const PerturbationSpec q = region();
    start_z_.clear();
    jumps_.clear();
    for (size_t i = 0; i < s.id.size(); ++i)
      if (q.contains(s.position[i])) start_z_.emplace_back(s.id[i], s.position[i][2]);
    // In id order: the mean is summed the same way whatever the engine's grain order.
    std::sort(start_z_.begin(), start_z_.end());
    perturbing_ = true;
    record_ = {};
  }
  void finish_record() {
    const ContactPeak c = sim_.contact_peak(replica_);
    const GrainKinematics s = sim_.motion(replica_);
    std::unordered_map<std::int64_t, double> z;
    for (size_t i = 0; i < s.id.size(); ++i) z[s.id[i]] = s.position[i][2];
    double sum = 0;
    for (const auto& [id, z0] : start_z_) {
      const auto jump = jumps_.find(id);
      sum += z.at(id) - z0 - (jump == jumps_.end() ? 0.0 : jump->second);
    }
    record_.measured = true;
    record_.max_overlap_r = c.overlap;
    record_.max_force_weights = c.force_per_mass / spec_.geometry.gravity;
    record_.mean_rise_m = start_z_.empty() ? std::nan("") : sum / start_z_.size();
    perturbing_ = false;
    start_z_.clear();
    jumps_.clear();
  }
};

// A silo scene made ready to run: the system with its step and skin resolved.
struct PreparedSilo {
  SystemSpec system;
  TimestepReport timestep;
};
PreparedSilo prepare_silo(const Scene& scene);

// A fresh silo scene on the engine with its protocol at the start: what every driver of a
// silo builds (silodem run, the accuracy harness's silo cases). `scene` must outlive it.
struct SiloSession {
  explicit SiloSession(const Scene& scene)
      : prep(prepare_silo(scene)),
        sim(prep.system),
        dev(sim, scene.silo),
        proto(scene.silo.protocol, dev) {
    sim.enable_silo(silo_planes(scene.silo.geometry));
  }
  PreparedSilo prep;
  Simulation sim;
  SiloDevice dev;
  Protocol proto;
};

}  // namespace silodem
