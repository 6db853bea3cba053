#include "simulation.hpp"

#include <sstream>

#include "engine.hpp"

namespace silodem {

Runtime::Runtime(int& argc, char** argv) { Kokkos::initialize(argc, argv); }
Runtime::~Runtime() { Kokkos::finalize(); }

std::string Runtime::backend() { return ExecSpace::name(); }
int Runtime::concurrency() { return ExecSpace().concurrency(); }

std::string Runtime::describe() {
  std::ostringstream o;
  o << "Kokkos version: " << KOKKOS_VERSION_MAJOR << "." << KOKKOS_VERSION_MINOR << "."
    << KOKKOS_VERSION_PATCH << "\n";
  o << "enabled backends:";
#ifdef KOKKOS_ENABLE_SERIAL
  o << " Serial";
#endif
#ifdef KOKKOS_ENABLE_OPENMP
  o << " OpenMP";
#endif
#ifdef KOKKOS_ENABLE_CUDA
  o << " Cuda";
#endif
  o << "\n";
  o << "default execution space: " << ExecSpace::name() << "\n";
  o << "concurrency: " << ExecSpace().concurrency() << "\n";
  o << "precision: " << (sizeof(real) == 8 ? "double" : "float") << "\n";
  o << "\nKokkos configuration:\n";
  Kokkos::print_configuration(o, false);
  return o.str();
}

Simulation::Simulation(const SystemSpec& spec) : engine_(std::make_unique<Engine>(spec)) {}
Simulation::~Simulation() = default;
void Simulation::advance(long steps) { engine_->advance(steps); }
void Simulation::rebuild() { engine_->rebuild(); }
double Simulation::time() const { return engine_->time(); }
long Simulation::step_count() const { return engine_->step_count(); }
long Simulation::rebuild_count() const { return engine_->rebuild_count(); }
int Simulation::grain_count() const { return engine_->grain_count(); }
double Simulation::timestep() const { return engine_->timestep(); }
GrainSnapshot Simulation::snapshot() const { return engine_->snapshot(); }
std::vector<ContactRecord> Simulation::contacts() const { return engine_->contacts(); }
EnergyReport Simulation::energy() const { return engine_->energy(); }
Vec3d Simulation::momentum() const { return engine_->momentum(); }

}  // namespace silodem
