// Plain description of a system to simulate: what the host hands to the engine.
// No Kokkos here, so host code (scene parsing, I/O, CLI) compiles without the device compiler.
#pragma once

#include <array>
#include <cmath>
#include <cstdint>
#include <stdexcept>
#include <string>
#include <utility>
#include <vector>

namespace silodem {

using Vec3d = std::array<double, 3>;

struct Material {
  double density = 1500.0;
  double youngs_modulus = 1e8;
  double poisson_ratio = 0.3;
  double restitution = 0.9;
  double friction = 0.5;
};

// Rayleigh time of a grain: t_R = pi r sqrt(rho/G) / (0.1631 nu + 0.8766), G = E/(2(1+nu)).
inline double rayleigh_time(double radius, const Material& m) {
  const double G = m.youngs_modulus / (2.0 * (1.0 + m.poisson_ratio));
  return 3.14159265358979323846 * radius * std::sqrt(m.density / G) /
         (0.1631 * m.poisson_ratio + 0.8766);
}

// Effective Young's modulus of a contact, 1/E* = (1-nu1^2)/E1 + (1-nu2^2)/E2.
inline double effective_youngs_modulus(const Material& a, const Material& b) {
  return 1.0 / ((1 - a.poisson_ratio * a.poisson_ratio) / a.youngs_modulus +
                (1 - b.poisson_ratio * b.poisson_ratio) / b.youngs_modulus);
}

// Effective shear modulus of a contact, 1/G* = 2(2-nu1)(1+nu1)/E1 + 2(2-nu2)(1+nu2)/E2.
inline double effective_shear_modulus(const Material& a, const Material& b) {
  return 1.0 / (2 * (2 - a.poisson_ratio) * (1 + a.poisson_ratio) / a.youngs_modulus +
                2 * (2 - b.poisson_ratio) * (1 + b.poisson_ratio) / b.youngs_modulus);
}

struct GrainSpec {
  std::int64_t id = 0;
  double diameter = 0;
  Vec3d position{0, 0, 0};
  Vec3d velocity{0, 0, 0};
  Vec3d angular_velocity{0, 0, 0};
};

enum class WallType { plane, rectangle, cylinder, floor_with_hole };
enum class HoleShape { circle, slot };

struct WallSpec {
  WallType type = WallType::plane;
  std::string name;  // for messages and outputs, e.g. "walls[2]"
  // plane: point, normal. rectangle: point (centre), normal, axis_u with half_u/half_v
  // (axis_v = normal x axis_u). cylinder: point on the axis, axis, radius.
  // floor_with_hole: point (orifice centre), normal (up), hole shape, hole_diameter
  // (circle diameter or slot width), axis_u (direction the slot runs), open.
  Vec3d point{0, 0, 0};
  Vec3d normal{0, 0, 1};
  Vec3d axis{0, 0, 1};
  Vec3d axis_u{1, 0, 0};
  double half_u = 0, half_v = 0;
  double radius = 0;
  HoleShape hole = HoleShape::circle;
  double hole_diameter = 0;
  bool open = true;
};

inline GrainSpec grain_spec(std::int64_t id, double diameter, Vec3d position,
                            Vec3d velocity = {0, 0, 0}, Vec3d angular_velocity = {0, 0, 0}) {
  GrainSpec g;
  g.id = id;
  g.diameter = diameter;
  g.position = position;
  g.velocity = velocity;
  g.angular_velocity = angular_velocity;
  return g;
}

inline WallSpec plane_wall(Vec3d point, Vec3d normal) {
  WallSpec w;
  w.type = WallType::plane;
  w.name = "plane";
  w.point = point;
  w.normal = normal;
  return w;
}

struct DomainSpec {
  Vec3d min{0, 0, 0};
  Vec3d max{1, 1, 1};
  std::array<bool, 3> periodic{false, false, false};
};

// How the engine watches for numerical blow-up (Engine::check_health).
struct StabilitySpec {
  long check_every = 100;  // steps between checks; each costs one small reduction
  // Largest pair or wall overlap, as a fraction of the smaller radius. Not smaller: the 3D
  // reference silo's own fill impacts (9 cm grains of E = 1e8 at 13 m/s) reach 0.22 (Hertz).
  double max_overlap = 0.5;
  // Largest growth of the kinetic energy from one check to the next, beyond the energy that
  // gravity and the perturbation can supply in between (infinity: not watched).
  double energy_jump = 10;
};

enum class DriftFusion { automatic, fused, apart };
inline constexpr DriftFusion kDriftFusions[] = {DriftFusion::automatic, DriftFusion::fused,
                                                DriftFusion::apart};
// Its value of run.kick_drift.
inline const char* drift_fusion_name(DriftFusion f) {
  switch (f) {
    case DriftFusion::fused:
      return "fused";
    case DriftFusion::apart:
      return "apart";
    case DriftFusion::automatic:
      break;
  }
  return "auto";
}

// Grains up to which run.kick_drift = "auto" fuses on a GPU: about one wave of the fused pass
// on an H100 or H200 (132 SMs with one block of 256 threads each: 33 792), measured in double
// on the default layout (perf/RESULTS.md: fused wins at 16 000 grains, apart at 128 000).
inline constexpr int kFusedGrainsMax = 32768;

struct SystemSpec {
  DomainSpec domain;
  Vec3d gravity{0, 0, -9.81};
  Material grain_material;
  Material wall_material{1500.0, 1e8, 0.3, 0.9, 0.5};
  std::vector<GrainSpec> grains;
  std::vector<WallSpec> walls;
  double timestep = 0;  // seconds, resolved (no "auto" here)
  double skin = 0;      // absolute neighbour skin, metres
  // Neighbour rebuild policy. 0: rebuild when a grain has moved half the skin since the last
  // build (safe at any speed). N > 0: rebuild every N steps with no displacement check, as
  // LIGGGHTS' `neigh_modify every N check no`; contacts that form between builds are missed.
  // For the accuracy study, which measures what that costs.
  long rebuild_every = 0;
  // With rebuild_every = 0, the host reads the device's displacement watch every few steps,
  // not every step: as many as the fastest grain at twice its speed, plus gravity and any
  // imposed perturbation, needs to close the rest of half the skin, at most this many.
  // Trajectories do not depend on when the list is rebuilt, so this changes no result; a step
  // that ran on a list past half its skin is counted (Engine::late_rebuild_count). 1: every step.
  long list_check_max_interval = 50;
  // Layout of the force passes on a GPU (run.device_block, run.gather_lanes): threads per
  // block of the pair and gather passes, and vector lanes per grain in the gather; 0:
  // automatic. A layout other than the default changes the order of a grain's sums (not
  // the physics).
  int device_block = 0;
  int gather_lanes = 0;
  // One pass for a step's gather, walls and closing kick and the next step's opening kick and
  // drift, or the two passes apart (run.kick_drift). The same arithmetic either way: the same
  // trajectory to the bit. Automatic: fused on a CPU, and on a GPU while the grains fit one
  // wave of the fused pass (kFusedGrainsMax): there it saves a launch per step, beyond it its
  // register count (about 180 in double, one block of 256 threads per SM) costs more than the
  // launch (perf/RESULTS.md, "The fused pass and its registers").
  DriftFusion drift_fusion = DriftFusion::automatic;
  // Largest initial overlap accepted, as a fraction of the smaller diameter of the pair.
  double overlap_tolerance = 0.05;
  // Largest diameter the cell grid must serve, for grains added later (0: from `grains`).
  double max_grain_diameter = 0;
  StabilitySpec stability;
};

// A run-time failure of the simulation itself (a grain left the domain, ...), as opposed to
// bad input, which std::invalid_argument reports before anything runs.
struct SimulationError : std::runtime_error {
  using std::runtime_error::runtime_error;
};

// outside_domain: only for a replica of an ensemble (a single system reports a grain outside
// the domain as a SimulationError that names the bounds).
enum class BlowUpCause { non_finite, overlap, energy_jump, outside_domain };
inline const char* to_string(BlowUpCause c) {
  switch (c) {
    case BlowUpCause::non_finite:
      return "non_finite";
    case BlowUpCause::overlap:
      return "overlap";
    case BlowUpCause::energy_jump:
      return "energy_jump";
    case BlowUpCause::outside_domain:
      return "outside_domain";
  }
  return "?";
}

// The state has stopped making physical sense; the engine stops at the check that saw it.
struct BlowUpError : SimulationError {
  BlowUpError(const std::string& message, BlowUpCause cause, long step, double time,
              std::vector<std::int64_t> ids)
      : SimulationError(message), cause(cause), step(step), time(time), ids(std::move(ids)) {}
  BlowUpCause cause;
  long step;
  double time;
  std::vector<std::int64_t> ids;  // the grains that show it, worst first
  int replica = 0;                // of an ensemble: the replica of the first of them
};

// Host copy of the grain state, in the engine's current order.
struct GrainSnapshot {
  double time = 0;
  std::int64_t step = 0;
  std::vector<std::int64_t> id;
  std::vector<double> radius;
  std::vector<Vec3d> position, velocity, angular_velocity, force, torque;
  std::vector<int> replica;  // of an ensemble (all 0 for a single system)
};

// Where a replica's grains are and how they move, without the rest of a snapshot: what the
// protocol needs for insertion and re-injection, in one small readback.
struct GrainKinematics {
  double time = 0;
  std::vector<std::int64_t> id;
  std::vector<Vec3d> position, velocity;
};

// One touching contact. id_b = -1 for a wall, then `wall` is the wall index.
struct ContactRecord {
  std::int64_t id_a = 0;
  std::int64_t id_b = -1;
  int wall = -1;
  int feature = 0;
  double overlap = 0;
  double r_eff = 0;       // effective radius R* of the contact
  Vec3d normal{0, 0, 0};  // unit, from b (or wall) towards a
  Vec3d normal_force{0, 0, 0};
  Vec3d tangential_force{0, 0, 0};
  Vec3d tangential_spring{0, 0, 0};
};

// One replica of an ensemble that blew up: frozen at the check that saw it while the others
// went on. The state and contacts are those of that moment.
struct ReplicaFailure {
  int replica = 0;
  BlowUpCause cause = BlowUpCause::non_finite;
  long step = 0;  // the replica's own step
  double time = 0;
  std::vector<std::int64_t> ids;  // the grains that show it, worst first
  std::string message;
  GrainSnapshot state;
  std::vector<ContactRecord> contacts;
};

// Thrown by Engine::advance of an ensemble once every step asked for is done for the healthy
// replicas: the replicas that blew up during the call, each frozen since. Cannot be missed by
// a caller that does not look for it, unlike a flag.
struct ReplicaBlowUps : SimulationError {
  explicit ReplicaBlowUps(std::vector<ReplicaFailure> f)
      : SimulationError(summary(f)), failures(std::move(f)) {}
  std::vector<ReplicaFailure> failures;

 private:
  static std::string summary(const std::vector<ReplicaFailure>& f) {
    return std::to_string(f.size()) +
           " replica(s) of the ensemble blew up and were frozen; the others went on. First: " +
           (f.empty() ? std::string("none") : f.front().message);
  }
};

// Protocol counters kept on the device (silo_hooks.hpp), as the host reads them.
struct SiloCounters {
  long long crossings_down = 0;
  long long crossings_up = 0;
  long long last_crossing_step = -1;
  long long reinjected = 0;  // grains that reached the re-injection plane since the last take
};

// Where the discharge protocol watches and acts.
struct SiloPlanes {
  double detector_z = 0;  // crossings of this plane are counted
  double reinject_z = 0;  // grains reaching it are handed to the host for re-injection
};

// How the perturbation drives the grains in its region (protocol.perturb_drive). Both act at
// the two half-kicks of each step, after the forces (kernels/perturb_drive.hpp).
//   kinematic: the velocity is set to the target (SPEC §4 read literally: a piston);
//   force_limited: pulled towards the target by at most max_force_weights grain weights per
//   component, every contact force and gravity acting.
enum class PerturbDrive { kinematic, force_limited };
inline constexpr PerturbDrive kPerturbDrives[] = {PerturbDrive::kinematic,
                                                  PerturbDrive::force_limited};
// Its value of protocol.perturb_drive.
inline const char* perturb_drive_name(PerturbDrive d) {
  return d == PerturbDrive::force_limited ? "force_limited" : "kinematic";
}

// The perturbation of SPEC §4: grains inside the region are driven towards vz up and random
// horizontal velocities (along x only in the box, the quasi-2D region: no velocity across
// the gap), redrawn every step while active.
struct PerturbationSpec {
  bool active = false;
  bool cylindrical = false;  // false: |x - centre_x| <= half_width (all y); true: a cylinder
  Vec3d center{0, 0, 0};
  double half_width = 0;
  double z_low = 0, z_high = 0;
  double vz = 0;
  double horizontal = 0;
  std::uint64_t seed = 0;
  PerturbDrive drive = PerturbDrive::kinematic;
  double max_force_weights = 100;  // force_limited: kappa, in weights m |g| of the grain

  // The device's test (kernels/silo_hooks.hpp, PerturbationRegion::contains), on the host.
  bool contains(const Vec3d& x) const {
    if (x[2] < z_low || x[2] > z_high) return false;
    const double dx = x[0] - center[0], dy = x[1] - center[1];
    return cylindrical ? dx * dx + dy * dy <= half_width * half_width : std::fabs(dx) <= half_width;
  }
};

// The deepest contact and the largest normal contact force of a replica since the host last
// reset them (Engine::reset_contact_peak): what a perturbation did to its contacts.
struct ContactPeak {
  double overlap = 0;         // over the smaller radius of the contact
  double force_per_mass = 0;  // normal force over the lighter grain's mass, m/s^2
};

struct GrainMove {
  std::int64_t id = 0;
  Vec3d position{0, 0, 0};
  Vec3d velocity{0, 0, 0};
};

// Everything needed to continue a run bitwise: grains in the engine's order, forces, the
// positions of the last list build, all springs, counters.
struct EngineState {
  long steps = 0, rebuilds = 0;
  double time = 0;
  Vec3d grid_origin{0, 0, 0};
  std::vector<std::int64_t> id;
  std::vector<double> radius;
  std::vector<Vec3d> position, velocity, angular_velocity, force, torque, position_at_build;
  int wall_features = 0;
  std::vector<double> wall_spring;   // grain-major: (grain, feature, component)
  std::vector<int> list_partners;    // the list at the last build, to check the rebuilt one
  std::vector<double> list_springs;  // slot-major: (slot, component)
  SiloCounters counters;
  std::vector<std::int64_t> reinject_ids;
  bool silo = false;
  SiloPlanes planes;
  PerturbationSpec perturbation;
  std::vector<char> floor_open;  // per floor wall, in scene order of floors
  // Gravity at the save (Engine::set_gravity may have changed the spec's); absent in
  // checkpoints written before it was saved.
  bool has_gravity = false;
  Vec3d gravity{0, 0, 0};
  // Grains were moved by hand (re-injection) since the last build, on a fixed rebuild
  // interval: the next step rebuilds before any force (absent in older checkpoints: false).
  bool rebuild_pending = false;
  ContactPeak contact_peak;  // silo only (absent in older checkpoints: zero)
};

struct EnergyReport {
  double translational = 0;
  double rotational = 0;
  double elastic = 0;        // normal Hertz springs, grain-grain and grain-wall
  double gravitational = 0;  // -m g.x summed
  double total() const { return translational + rotational + elastic + gravitational; }
};

}  // namespace silodem
