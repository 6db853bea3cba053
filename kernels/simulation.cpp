#include "simulation.hpp"

#include <cstdlib>
#include <cstring>
#include <sstream>

#ifdef KOKKOS_ENABLE_OPENMP
#include <omp.h>
#endif

#include "engine.hpp"
#include "kernel_timer.hpp"

namespace silodem {

Runtime::Runtime(int& argc, char** argv) {
  // Kokkos answers --help with its own flags; the user asked for the program's. Hidden from
  // it under names it ignores, and put back once it has taken its --kokkos-* flags.
  static char help_long[] = "--help", help_short[] = "-h";
  static char hidden_long[] = "--silodem-help", hidden_short[] = "--silodem-h";
  for (int i = 1; i < argc; ++i) {
    if (std::strcmp(argv[i], help_long) == 0) argv[i] = hidden_long;
    if (std::strcmp(argv[i], help_short) == 0) argv[i] = hidden_short;
  }
#ifdef KOKKOS_ENABLE_OPENMP
  // Kokkos warns on every start when OMP_PROC_BIND is unset. The OpenMP runtime has read its
  // environment before main, and unset means unbound to it, so "false" changes nothing but
  // the warning; a user who binds threads sets the variable (README, Running).
  if (!std::getenv("OMP_PROC_BIND") && !std::getenv("OMP_PLACES"))
    setenv("OMP_PROC_BIND", "false", 0);
#endif
  Kokkos::initialize(argc, argv);
  for (int i = 1; i < argc; ++i) {
    if (argv[i] == hidden_long) argv[i] = help_long;
    if (argv[i] == hidden_short) argv[i] = help_short;
  }
}
Runtime::~Runtime() {
  Kokkos::finalize();
}

std::string Runtime::precision() {
#if defined(SILODEM_PRECISION_FLOAT)
  return "float";
#elif defined(SILODEM_PRECISION_MIXED)
  return "mixed";
#else
  return "double";
#endif
}

std::string Runtime::host_instruction_set() {
#ifdef SILODEM_HOST_MARCH
  const std::string march = SILODEM_HOST_MARCH;
  return march.empty() ? "compiler default" : "-march=" + march;
#else
  return "compiler default";
#endif
}

std::string Runtime::backend() {
  return ExecSpace::name();
}
int Runtime::concurrency() {
  return ExecSpace().concurrency();
}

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
#ifdef KOKKOS_ENABLE_OPENMP
  static const char* const binding[] = {"false (unbound)", "true", "master", "close", "spread"};
  const int bind = static_cast<int>(omp_get_proc_bind());
  o << "OpenMP thread binding: " << (bind >= 0 && bind <= 4 ? binding[bind] : "other") << "\n";
#endif
  o << "precision: " << precision() << "\n";
  o << "host instruction set: " << host_instruction_set() << "\n";
  o << "\nKokkos configuration:\n";
  Kokkos::print_configuration(o, false);
  return o.str();
}

void Runtime::enable_kernel_timer() {
  perf::KernelTimer::enable();
}
std::string Runtime::kernel_timer_report() {
  return perf::KernelTimer::report_string();
}

Simulation::Simulation(const SystemSpec& spec) : engine_(std::make_unique<Engine>(spec)) {}
Simulation::Simulation(const std::vector<SystemSpec>& replicas)
    : engine_(std::make_unique<Engine>(replicas)) {}
Simulation::Simulation(const SystemSpec& spec, const EngineState& state)
    : engine_(std::make_unique<Engine>(spec, state)) {}
Simulation::Simulation(const std::vector<SystemSpec>& replicas,
                       const std::vector<EngineState>& states)
    : engine_(std::make_unique<Engine>(replicas, states)) {}
Simulation::~Simulation() = default;
void Simulation::advance(long steps) {
  engine_->advance(steps);
}
void Simulation::rebuild() {
  engine_->rebuild();
}
int Simulation::replica_count() const {
  return engine_->replica_count();
}
void Simulation::set_active(int r, bool active) {
  engine_->set_active(r, active);
}
double Simulation::time(int r) const {
  return engine_->time(r);
}
long Simulation::step_count(int r) const {
  return engine_->step_count(r);
}
long Simulation::ensemble_step_count() const {
  return engine_->ensemble_step_count();
}
long Simulation::rebuild_count(int r) const {
  return engine_->rebuild_count(r);
}
long Simulation::late_rebuild_count() const {
  return engine_->late_rebuild_count();
}
long Simulation::list_build_count() const {
  return engine_->list_build_count();
}
long Simulation::look_count() const {
  return engine_->look_count();
}
int Simulation::device_block() const {
  return engine_->launch_shape().block;
}
int Simulation::gather_lanes() const {
  return engine_->launch_shape().lanes;
}
const char* Simulation::kick_drift() const {
  return drift_fusion_name(engine_->drift_fusion());
}
bool Simulation::kick_drift_fused() const {
  return engine_->fuse_now();
}
int Simulation::grain_count() const {
  return engine_->grain_count();
}
int Simulation::grain_count(int r) const {
  return engine_->grain_count(r);
}
double Simulation::timestep(int r) const {
  return engine_->timestep(r);
}
GrainSnapshot Simulation::snapshot() const {
  return engine_->snapshot();
}
GrainSnapshot Simulation::snapshot(int r) const {
  return engine_->snapshot(r);
}
GrainKinematics Simulation::motion(int r) const {
  return engine_->motion(r);
}
std::vector<ContactRecord> Simulation::contacts() const {
  return engine_->contacts();
}
std::vector<ContactRecord> Simulation::contacts(int r) const {
  return engine_->contacts(r);
}
EnergyReport Simulation::energy() const {
  return engine_->energy();
}
Vec3d Simulation::momentum() const {
  return engine_->momentum();
}
double Simulation::kinetic_energy() const {
  return engine_->kinetic_energy();
}
double Simulation::kinetic_energy(int r) const {
  return engine_->kinetic_energy(r);
}
double Simulation::kinetic_energy_in(const PerturbationSpec& region, int r) const {
  return engine_->kinetic_energy_in(r, region);
}
EngineState Simulation::save_state() const {
  return engine_->save_state();
}
EngineState Simulation::save_state(int r) const {
  return engine_->save_state(r);
}
void Simulation::enable_silo(const SiloPlanes& planes, int r) {
  engine_->enable_silo(r, planes);
}
SiloCounters Simulation::silo_counters(int r) const {
  return engine_->silo_counters(r);
}
std::vector<std::int64_t> Simulation::take_reinjected(int r) {
  return engine_->take_reinjected(r);
}
void Simulation::set_perturbation(const PerturbationSpec& p, int r) {
  engine_->set_perturbation(r, p);
}
ContactPeak Simulation::contact_peak(int r) const {
  return engine_->contact_peak(r);
}
void Simulation::reset_contact_peak(int r) {
  engine_->reset_contact_peak(r);
}
void Simulation::set_gravity(const Vec3d& g, int r) {
  engine_->set_gravity(r, g);
}
void Simulation::set_orifice_open(bool open, int r) {
  engine_->set_orifice_open(r, open);
}
void Simulation::add_grains(const std::vector<GrainSpec>& g, int r) {
  engine_->add_grains(r, g);
}
void Simulation::relocate(const std::vector<GrainMove>& m, int r) {
  engine_->relocate(r, m);
}

}  // namespace silodem
