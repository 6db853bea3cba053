// Kokkos-free face of the engine, for host code compiled without the device compiler.
#pragma once

#include <memory>
#include <string>
#include <vector>

#include "system.hpp"

namespace silodem {

// Initialises and finalises Kokkos. One per process, before any Simulation.
class Runtime {
 public:
  // threads <= 0 keeps Kokkos' own choice (OMP_NUM_THREADS, --kokkos-num-threads).
  Runtime(int& argc, char** argv);
  ~Runtime();
  Runtime(const Runtime&) = delete;
  Runtime& operator=(const Runtime&) = delete;

  // e.g. "OpenMP" or "Cuda"
  static std::string backend();
  // "double", "mixed" or "float": the device scalars this engine was built with
  // (SILODEM_PRECISION).
  static std::string precision();
  // The -march= the CPU kernels were built with (cmake/HostArch.cmake).
  static std::string host_instruction_set();
  // Human-readable description: version, backends, default space, threads or devices.
  static std::string describe();
  static int concurrency();
  // Time per kernel (fenced at each kernel's end; see kernel_timer.hpp) from now on, and the
  // table so far, slowest first.
  static void enable_kernel_timer();
  static std::string kernel_timer_report();
};

class Engine;

// One system, or an ensemble of independent replicas in one set of device arrays (see
// Engine). Without a replica argument, a method is about replica 0, the only one of a single
// system; snapshot() and contacts() without it cover every grain.
class Simulation {
 public:
  explicit Simulation(const SystemSpec& spec);
  explicit Simulation(const std::vector<SystemSpec>& replicas);
  // Continue a saved run (see Engine): bitwise the same as if it had never stopped.
  Simulation(const SystemSpec& spec, const EngineState& state);
  Simulation(const std::vector<SystemSpec>& replicas, const std::vector<EngineState>& states);
  ~Simulation();
  Simulation(const Simulation&) = delete;
  Simulation& operator=(const Simulation&) = delete;

  void advance(long steps);
  void rebuild();

  int replica_count() const;
  // A frozen replica (false) does not move; the others go on.
  void set_active(int replica, bool active);

  double time(int replica = 0) const;
  long step_count(int replica = 0) const;
  long ensemble_step_count() const;  // Engine::ensemble_step_count
  long rebuild_count(int replica = 0) const;
  long late_rebuild_count() const;  // Engine::late_rebuild_count
  long list_build_count() const;    // Engine::list_build_count
  long look_count() const;          // Engine::look_count
  // The layout of the force passes as resolved (SystemSpec::device_block, gather_lanes; a
  // block of 0 is Kokkos' own choice).
  int device_block() const;
  int gather_lanes() const;
  // run.kick_drift ("auto", "fused" or "apart"), and whether the passes are fused now.
  const char* kick_drift() const;
  bool kick_drift_fused() const;
  int grain_count() const;  // every grain
  int grain_count(int replica) const;
  double timestep(int replica = 0) const;

  GrainSnapshot snapshot() const;
  GrainSnapshot snapshot(int replica) const;
  GrainKinematics motion(int replica = 0) const;  // Engine::motion
  std::vector<ContactRecord> contacts() const;
  std::vector<ContactRecord> contacts(int replica) const;
  EnergyReport energy() const;
  Vec3d momentum() const;
  double kinetic_energy() const;
  double kinetic_energy(int replica) const;
  double kinetic_energy_in(const PerturbationSpec& region, int replica = 0) const;
  EngineState save_state() const;
  EngineState save_state(int replica) const;

  // The discharge protocol's hooks (kernels/silo_hooks.hpp).
  void enable_silo(const SiloPlanes& planes, int replica = 0);
  SiloCounters silo_counters(int replica = 0) const;
  std::vector<std::int64_t> take_reinjected(int replica = 0);
  void set_perturbation(const PerturbationSpec& p, int replica = 0);
  // Engine::contact_peak, reset_contact_peak: what a perturbation did to the contacts.
  ContactPeak contact_peak(int replica = 0) const;
  void reset_contact_peak(int replica = 0);
  void set_orifice_open(bool open, int replica = 0);
  void set_gravity(const Vec3d& g, int replica = 0);  // m/s^2, from the next step on
  void add_grains(const std::vector<GrainSpec>& grains, int replica = 0);
  void relocate(const std::vector<GrainMove>& moves, int replica = 0);

 private:
  std::unique_ptr<Engine> engine_;
};

}  // namespace silodem
