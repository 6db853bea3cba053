// The discharge protocol of SPEC §4 as an explicit state machine:
//   FILL -> SETTLE -> FLOW <-> (CLOG -> PERTURB -> RELAX) -> DONE
// It sees the simulation only through ProtocolDevice, so it runs the same against the engine
// and against a scripted fake (tests). It works in whole steps and advances in chunks whose
// length depends only on the simulation's state, never on the wall clock, so that a run
// resumed from a checkpoint takes exactly the same chunks as one that never stopped.
#pragma once

#include <array>
#include <cstdint>
#include <string>
#include <vector>

#include <nlohmann/json.hpp>

#include "kernels/system.hpp"

namespace silodem {

enum class ProtocolState { fill, settle, flow, clog, perturb, relax, done };
constexpr int kProtocolStates = 7;
const char* state_name(ProtocolState s);
// "fill 3, settle 12, flow 40" from an ensemble's counts of members per state (progress.json's
// "states": names of state_name, and "blown_up"), in the protocol's order; empty for none.
std::string describe_states(const nlohmann::json& states);

struct ProtocolParams {
  long avalanches = 200;                // counted avalanches to record
  bool count_first = false;             // does the avalanche after the first opening count?
  double t_wait = 0;                    // s without a crossing that make a clog
  double t_pert = 0.5;                  // s of perturbation
  double t_relax = 0;                   // s after the perturbation before counting again
  double settle_kinetic_energy = 1e-9;  // J
  double settle_max_time = 20;          // s; beyond it the run stops with an error
  // Past settle_max_time: false stops the run with an error (SPEC §4); true opens the orifice
  // anyway and records that the pile did not settle (Protocol::unsettled). Grains held
  // between two contacts on their spin axis can keep a settle at 1e-9 J from ever ending,
  // and only the first avalanche, left out of the statistics by default, starts from it.
  bool settle_open_at_cap = false;
  double settle_check_interval = 0.01;  // s between kinetic-energy checks
  long grain_count = 0;                 // grains to insert
  double fill_interval = 0.02;          // s between insertion batches
  long fill_batch = 60;                 // grains per batch, at most
  double fill_max_time = 30;            // s; beyond it the run stops with an error
  double max_avalanche_time = 100;      // s; a flow that never clogs stops the run here
  double check_interval = 0.005;        // s between reads of the device counters in FLOW
  // > 0: a clog is confirmed before t_wait has passed as soon as no grain has crossed for a
  // check interval and the grains over the orifice (the perturbation region) hold less
  // kinetic energy than this (J). 0: off (the reference protocol waits t_wait).
  double early_clog_kinetic_energy = 0;
  // > 0: gravity (m/s^2, along -z) while filling, the scene's `gravity` from the settle on.
  // At high g, grains rained in from the top hit the pile at tens of m/s and overlap by half
  // a radius (Hertz); filled at 9.8 m/s^2, the pile is the same pile, then pressed by the
  // scene's gravity before it settles. 0: the scene's gravity throughout.
  double fill_gravity = 0;
  double gravity = 9.81;  // the scene's, m/s^2
  // The protocol acts only at steps (the silo's own count) that are multiples of this: every
  // chunk ends on one, so each wait (t_wait, t_pert, t_relax, the fill and check intervals)
  // ends on the first such step at or after its time. 1: at the exact step. In an ensemble,
  // silos started together then end their chunks at the same steps, and one stop of the
  // ensemble serves all of them instead of one each (perf/RESULTS.md).
  long align_steps = 1;
};

// What one perturbation did (avalanches.csv, on the row of the avalanche it started).
struct PerturbationRecord {
  bool measured = false;         // false: no perturbation preceded (the first avalanche)
  double max_overlap_r = 0;      // deepest contact overlap, in radii of the smaller grain
  double max_force_weights = 0;  // largest normal contact force, in weights m |g| of the grain
  double mean_rise_m = 0;        // mean rise of the grains that were in the region at its start
};

struct Avalanche {
  long index = 0;
  long size = 0;         // net grains across the detection plane
  double t_start = 0;    // flow (re)started
  double t_clog = 0;     // last crossing (t_start if none)
  double duration = 0;   // t_clog - t_start
  double flow_rate = 0;  // size / duration, 0 for an instantaneous one
  bool counted = true;
  PerturbationRecord perturbation;  // of the perturbation that started it
};

class ProtocolDevice {
 public:
  virtual ~ProtocolDevice() = default;
  virtual long step() const = 0;
  virtual double timestep() const = 0;
  virtual void advance(long steps) = 0;
  virtual SiloCounters counters() const = 0;
  virtual double kinetic_energy() const = 0;
  // Of the grains over the orifice (early clog confirmation); the whole by default.
  virtual double orifice_kinetic_energy() const { return kinetic_energy(); }
  virtual long grain_count() const = 0;
  // Inserts up to `count` grains; returns how many found room.
  virtual long insert(long count) = 0;
  virtual void set_orifice_open(bool open) = 0;
  virtual void set_perturbation(bool active) = 0;
  // What the perturbation that set_perturbation(false) just ended did; none by default.
  virtual PerturbationRecord perturbation_record() const { return {}; }
  // Gravity of magnitude g (m/s^2) along -z from now on (ProtocolParams::fill_gravity).
  virtual void set_gravity(double g) = 0;
  // Called after every chunk: grains that reached the re-injection plane go back on top.
  virtual void reinject() = 0;
  virtual void on_clog(const Avalanche&) {}
  // Where the kinetic energy is, in words, for the error of a settle that never ends.
  virtual std::string describe_kinetic_energy() const { return ""; }
};

// Why a run stopped before its avalanches were done: the protocol ends in DONE and says so.
struct ProtocolError : std::runtime_error {
  using std::runtime_error::runtime_error;
};

class Protocol {
 public:
  Protocol(const ProtocolParams& params, ProtocolDevice& device);

  // Runs one chunk. Returns false once the protocol is DONE.
  bool advance();
  ProtocolState state() const { return state_; }
  const std::vector<Avalanche>& avalanches() const { return avalanches_; }
  long counted() const;
  // Simulated seconds spent in each state.
  std::array<double, kProtocolStates> state_time() const;
  // Empty when the run ended as asked; otherwise why it stopped (also when it threw).
  const std::string& stop_reason() const { return stop_reason_; }
  const ProtocolParams& params() const { return p_; }
  // Clogs confirmed before t_wait by protocol.early_clog_kinetic_energy.
  long early_clogs() const { return early_clogs_; }
  // Empty if the settle ended below settle_kinetic_energy (or has not ended); otherwise why
  // the orifice opened on an unsettled pile (ProtocolParams::settle_open_at_cap).
  const std::string& unsettled() const { return unsettled_; }
  double settle_end_kinetic_energy() const { return settle_end_kinetic_energy_; }

  nlohmann::json save() const;
  void restore(const nlohmann::json& j);

 private:
  void enter(ProtocolState s);
  void record(long size, long start_step, long clog_step, long detected_step);
  long steps_of(double seconds) const;
  // Advances to the first multiple of align_steps at or after `target`, at least one step.
  void advance_to(long target);
  // No crossing since this step means a clog (FLOW and RELAX watch for it).
  long clog_deadline() const;
  // One chunk of watching the detection plane, up to `limit` and never past the clog
  // deadline; returns the counters after it.
  SiloCounters watch(long limit);

  ProtocolParams p_;
  ProtocolDevice& dev_;
  ProtocolState state_ = ProtocolState::fill;
  long state_start_ = 0;     // step at which the state began
  long window_start_ = 0;    // FLOW: flow start; RELAX: perturbation end
  long last_activity_ = -1;  // latest crossing step seen in the current window
  long long net_base_ = 0;   // net crossings at the start of the window
  long next_insert_ = 0;     // FILL: step of the next batch
  std::array<long, kProtocolStates> state_steps_{};
  std::vector<Avalanche> avalanches_;
  std::string stop_reason_;
  std::string unsettled_;
  // J, at the opening; -1 before it; NaN if opened but not recorded (an older checkpoint).
  double settle_end_kinetic_energy_ = -1;
  long wait_steps_ = 0, pert_steps_ = 0, relax_steps_ = 0, check_steps_ = 0;
  long early_clogs_ = 0;
  PerturbationRecord pending_;  // of the last perturbation, for the avalanche it starts
  bool gravity_set_ = false;    // fill_gravity applied since construction or restore
  // No crossing for a check interval and the grains over the orifice at rest.
  bool clogged_early();
  void open_orifice(double kinetic_energy);
};

struct AvalancheStatistics {
  long n = 0;
  double mean = 0, std = 0, stderr_ = 0;  // sample standard deviation (n - 1)
  double mean_flow_rate = 0;              // sum of sizes / sum of durations
};
AvalancheStatistics statistics(const std::vector<Avalanche>& all);

// Mean, sample standard deviation (n - 1) and standard error of the mean of `x`; std and
// stderr are NaN (unknown, null in JSON) for fewer than two values: one value has no scatter
// to estimate them from, and 0 would claim an exact mean. No values: the mean is NaN too.
struct SampleStatistics {
  double mean = 0, std = 0, stderr_ = 0;
};
SampleStatistics sample_statistics(const std::vector<double>& x);

// "<s> +- error" for messages: "12.5 +- 3.1", "12 (1 avalanche: no error)", or "-" for none.
std::string mean_with_error(double mean, double stderr_, long n);

}  // namespace silodem
