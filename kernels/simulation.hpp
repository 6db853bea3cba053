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
  // Human-readable description: version, backends, default space, threads or devices.
  static std::string describe();
  static int concurrency();
};

class Engine;

class Simulation {
 public:
  explicit Simulation(const SystemSpec& spec);
  ~Simulation();
  Simulation(const Simulation&) = delete;
  Simulation& operator=(const Simulation&) = delete;

  void advance(long steps);
  void rebuild();

  double time() const;
  long step_count() const;
  long rebuild_count() const;
  int grain_count() const;
  double timestep() const;

  GrainSnapshot snapshot() const;
  std::vector<ContactRecord> contacts() const;
  EnergyReport energy() const;
  Vec3d momentum() const;

 private:
  std::unique_ptr<Engine> engine_;
};

}  // namespace silodem
