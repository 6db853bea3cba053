// The DEM engine: owns the device state and advances it. Host code talks to it through
// simulation.hpp, which needs no Kokkos.
#pragma once

#include <limits>
#include <stdexcept>
#include <string>
#include <utility>
#include <vector>

#include "cell_grid.hpp"
#include "contact_law.hpp"
#include "contact_peak.hpp"
#include "integrator.hpp"
#include "launch_shape.hpp"
#include "neighbor_list.hpp"
#include "pair_forces.hpp"
#include "particles.hpp"
#include "replicas.hpp"
#include "silo_hooks.hpp"
#include "system.hpp"
#include "thread_ranges.hpp"
#include "wall_forces.hpp"

namespace silodem {

// Rows of grains that travel between host and device: ids, and positions and velocities side
// by side (3 + 3), with their host staging. Kept, and grown with room to spare.
struct GrainRows {
  std::string label;
  Kokkos::View<ParticleId*, MemSpace> ids;
  Kokkos::View<double* [6], Kokkos::LayoutRight, MemSpace> state;
  Kokkos::View<ParticleId*, MemSpace>::host_mirror_type ids_staged;
  Kokkos::View<double* [6], Kokkos::LayoutRight, MemSpace>::host_mirror_type state_staged;

  explicit GrainRows(std::string name) : label(std::move(name)) {}
  void reserve(int n) {
    if (static_cast<int>(ids.extent(0)) >= n) return;
    const int room = n + n / 2 + 64;
    ids = decltype(ids)(Kokkos::view_alloc(Kokkos::WithoutInitializing, label + "_ids"), room);
    state =
        decltype(state)(Kokkos::view_alloc(Kokkos::WithoutInitializing, label + "_state"), room);
    ids_staged = Kokkos::create_mirror_view(ids);
    state_staged = Kokkos::create_mirror_view(state);
  }
};

ContactConstants grain_grain_constants(const Material& g);
ContactConstants grain_wall_constants(const Material& g, const Material& w);

// One system, or an ensemble of independent replicas of one (silodem run --replicas): the
// same walls and grain size, each with its own step, gravity, materials, wall positions,
// grains and protocol hooks, in one set of arrays and one launch per kernel. Forces are summed
// in an order that does not depend on when the list was built, a list pass (when any grain has
// moved half the skin) rebuilds the replicas that have moved far enough to need one soon, and a
// force evaluation for one
// replica's new grains leaves the others untouched, so each replica's trajectory is bitwise
// the one it has alone (in a domain without periodic axes, where a rebuild also wraps
// coordinates). The methods without a replica argument are for a single system.
class Engine {
 public:
  explicit Engine(const SystemSpec& spec, const ExecSpace& exec = ExecSpace());
  explicit Engine(const std::vector<SystemSpec>& replicas, const ExecSpace& exec = ExecSpace());
  // Continue from a saved state: `spec` gives walls, materials, domain, step and skin; its
  // grains are ignored. The list is rebuilt exactly as it was, so the run continues bitwise.
  Engine(const SystemSpec& spec, const EngineState& state, const ExecSpace& exec = ExecSpace());
  // An ensemble from the saved states of its replicas (save_state(r)), which must be at the
  // same step.
  Engine(const std::vector<SystemSpec>& replicas, const std::vector<EngineState>& states,
         const ExecSpace& exec = ExecSpace());
  EngineState save_state() const;
  // Replica r alone: the state a single engine running it would have saved.
  EngineState save_state(int r) const;

  int replica_count() const { return static_cast<int>(rep_.size()); }
  // Freezes (false) or thaws a replica: a frozen one does not move and costs little.
  void set_active(int r, bool active);

  // --- what the discharge protocol uses (replica 0 without the argument) ---
  void enable_silo(const SiloPlanes& planes) { enable_silo(0, planes); }
  void enable_silo(int r, const SiloPlanes& planes);
  SiloCounters silo_counters(int r = 0) const;
  // Ids of the grains of replica r that reached the re-injection plane since the last call;
  // resets the count on the device.
  std::vector<ParticleId> take_reinjected(int r = 0);
  void set_perturbation(const PerturbationSpec& p) { set_perturbation(0, p); }
  void set_perturbation(int r, const PerturbationSpec& p);
  // The deepest contact and largest normal force of replica r while its perturbation was on,
  // since its last reset (zero before any, and without a silo: only a silo watches). One
  // small readback or write each.
  ContactPeak contact_peak(int r = 0) const;
  void reset_contact_peak(int r = 0);
  // Opens or closes the orifice of every floor_with_hole wall of replica r.
  void set_orifice_open(bool open) { set_orifice_open(0, open); }
  // Gravity of replica r (m/s^2) from the next step on.
  void set_gravity(int r, const Vec3d& g);
  void set_orifice_open(int r, bool open);
  // Adds grains (their ids must be new in the replica) and rebuilds; existing springs are kept.
  void add_grains(const std::vector<GrainSpec>& grains) { add_grains(0, grains); }
  void add_grains(int r, const std::vector<GrainSpec>& grains);
  // Moves grains (by id) to new positions and velocities; their wall springs are dropped,
  // and their pair springs open with the contacts they leave.
  void relocate(const std::vector<GrainMove>& moves) { relocate(0, moves); }
  void relocate(int r, const std::vector<GrainMove>& moves);
  double kinetic_energy() const;  // translational + rotational, on the device, every grain
  double kinetic_energy(int r) const;
  // The same over the grains of replica r inside `region` (its shape and bounds; `active` is
  // ignored).
  double kinetic_energy_in(const PerturbationSpec& region) const {
    return kinetic_energy_in(0, region);
  }
  double kinetic_energy_in(int r, const PerturbationSpec& region) const;

  // In an ensemble, a replica that blows up is frozen where the blow-up watch saw it and the
  // others go on; after the last step this throws ReplicaBlowUps naming it. A single system
  // throws BlowUpError at the check.
  void advance(long steps);
  // Rebuild the list and re-sort the grains now, whatever the displacement.
  void rebuild();
  // Move the origin of the binning grid by `offset` (m). Any origin gives a valid grid (grains
  // past a non-periodic edge go to the edge cell), so results change only by summation order;
  // tests use it to force a real re-sort at the next rebuild.
  void shift_cell_grid(const Vec3d& offset);

  // A replica's own step count: the ensemble's, less the steps it had not yet done when it
  // joined (restored from an earlier step than the others).
  long step_count(int r = 0) const {
    return (rep_[r].physics.active ? steps_ : rep_[r].frozen_since) + rep_[r].step_offset;
  }
  // Steps the ensemble has made (those of a replica frozen all along included).
  long ensemble_step_count() const { return steps_; }
  double time(int r = 0) const { return step_count(r) * static_cast<double>(rep_[r].physics.dt); }
  long rebuild_count(int r = 0) const { return rep_[r].rebuilds; }
  // Passes of the list build over the whole ensemble (one may serve several replicas).
  long list_build_count() const { return rebuilds_; }
  // Looks at the drift watch that found a step since the previous look had run on a list
  // past half its skin (contacts may have been missed). Zero unless grains accelerate far
  // beyond what the look-ahead allows (SystemSpec::list_check_max_interval).
  long late_rebuild_count() const { return late_rebuilds_; }
  long look_count() const { return looks_; }  // host reads of the drift watch
  double timestep(int r = 0) const { return rep_[r].physics.dt; }
  int grain_count() const { return p_.count; }
  int grain_count(int r) const { return rep_[r].count; }
  const Particles& particles() const { return p_; }
  const NeighborList& neighbor_list() const { return list_; }
  const CellGrid& grid() const { return grid_; }
  const PeriodicBox& periodic_box() const { return box_; }
  double skin() const { return skin_; }
  bool friction() const { return pair_friction_; }
  const LaunchShape& launch_shape() const { return shape_; }
  DriftFusion drift_fusion() const { return drift_fusion_; }
  // Whether a step's gather is fused with the next step's kick-drift, at the present grain
  // count (SystemSpec::drift_fusion).
  bool fuse_now() const;

  GrainSnapshot snapshot() const;  // every grain
  GrainSnapshot snapshot(int r) const;
  GrainKinematics motion(int r) const;          // ids, positions and velocities of replica r
  std::vector<ContactRecord> contacts() const;  // every contact
  std::vector<ContactRecord> contacts(int r) const;
  EnergyReport energy() const;  // single system
  Vec3d momentum() const;

 private:
  // Host copy of what belongs to one replica.
  struct Replica {
    ReplicaPhysics physics;
    Material grain_material;
    ContactConstants pair_constants, wall_constants;
    std::vector<FloorWithHoleWall> floors;
    PerturbationSpec perturbation;
    SiloPlanes planes;
    int count = 0;  // grains
    int begin = 0;  // its first grain: replicas are contiguous blocks after every sort
    long rebuilds = 0;
    long step_offset = 0;          // its step count less the ensemble's (<= 0), while active
    long frozen_since = 0;         // the ensemble's step when it was frozen: its clock stood still
    bool rebuild_pending = false;  // grains were moved by hand (relocate), fixed interval
    bool failed = false;           // blew up in an ensemble: frozen for good
  };

  void build_walls(const std::vector<SystemSpec>& specs);
  void setup_grid(const SystemSpec& spec);
  void compute_forces(bool advance);  // the pair pass, then the gather
  void pair_pass(bool advance);       // the pair-force kernel variant of this scene
  void check_domain();
  // Copies the drift watch to the host; reports a deep contact, counts a late rebuild.
  void read_drift_watch();
  // Steps until the next look, for a grain `margin` metres from half the skin.
  long steps_to_next_check(double margin) const;
  // The blow-up watch: NaN or Inf anywhere, an overlap too deep, a jump of kinetic energy.
  // Throws BlowUpError naming the step, the grains and the fix.
  void check_health();
  // The force passes flagged a contact past max_overlap (deep_contact.hpp): throws.
  [[noreturn]] void report_deep_contact();
  // A flag raised since the drift last carried it (a wall contact after grain 0 in the fused
  // gather and drift, or the last pass before grains are added) names grains by index: report
  // it before anything re-sorts or appends them. Throws for one system; in an ensemble the
  // replica it names is frozen.
  void report_flagged_deep_contact();
  // The report of a raised flag (throws for one system, freezes the replica in an ensemble),
  // then the flag lowered.
  void report_and_clear_deep_contact();
  // A grain larger than the cell grid was made for: throws, naming it.
  void check_diameter(const GrainSpec& g) const;
  // Grains for add_grains that the engine could not take: too large for the cell grid, not
  // finite, or outside the domain along an axis that is not periodic. Throws, naming the grain,
  // before anything has changed.
  void check_new_grains(const std::vector<GrainSpec>& grains) const;
  // check_health, and in an ensemble, the replica it names frozen and the check repeated for
  // the others, until it passes.
  void watch_health();
  // Freezes replica r of an ensemble for good and keeps its state for the report.
  void fail_replica(const BlowUpError& e);
  void fail_replica(int r, BlowUpCause cause, const std::vector<ParticleId>& ids,
                    const std::string& message);
  // The failures since the last throw, as one ReplicaBlowUps (nothing if none). Only advance
  // throws it: one found while grains are added or the list is rebuilt waits for the next call.
  void throw_failures();
  void refuse_if_failed(int r, const char* what) const;
  [[noreturn]] void throw_blow_up(BlowUpCause cause, const std::string& what,
                                  const std::vector<int>& grains, const GrainSnapshot& s) const;
  // The energy the next check compares with: now, after the host changed the state.
  void reset_energy_reference();
  // The forces at the current state, springs unmoved, in replica r only (the others untouched).
  void forces_now(int r);
  void upload_floors();   // every replica's floors to the device
  void upload_physics();  // the replica table
  void upload_silo();     // planes and perturbations
  void check_initial_overlaps(double tolerance) const;
  void init_common(const std::vector<SystemSpec>& specs);
  void restore(const std::vector<EngineState>& states);
  void allocate(int n);
  void upload_grains(const std::vector<GrainSpec>& grains, int offset, int r);
  // Rebuilds the replicas with due[r] != 0 (the others keep their order and list).
  void rebuild_replicas(const std::vector<int>& due);
  // The same when no replica's grain count changed since the last build and some are not due:
  // only the due replicas are binned, sorted and searched; the others' slots are copied.
  void rebuild_due_replicas(const std::vector<int>& due);
  // Per replica, the largest squared displacement of a grain since its list was built (zero for
  // a frozen replica): which replicas a rebuild must serve.
  const std::vector<double>& replica_displacements2();
  void update_blocks();
  // Grains [begin, end) of replica r, or every grain with r < 0.
  Kokkos::pair<int, int> block(int r) const;
  std::string replica_label(int r) const;
  template <bool F, bool P>
  void launch_pairs(bool advance);
  // On a host backend with the default layout, the pair pass takes one owner per work item
  // and sums each owner's share itself (PairForcesByOwner): fewer bytes per slot and the
  // owner read once. A device keeps one slot per thread.
  bool pairs_by_owner() const { return shape_.ranged() && !LaunchShape::on_device(); }
  // With Silo, `hooks` are those of the closing kick (its step: the next opening kick's).
  template <bool PF, bool WF, bool Silo>
  GatherAndKick<PF, WF, Silo> gather_kernel(bool advance, const SiloHooks& hooks) const;
  template <bool Silo>
  KickDrift<Silo> drift_kernel(const SiloHooks& hooks) const;
  // Silo: the closing kick drives the perturbation (only with advance: a look at the forces
  // of this instant kicks nothing).
  template <bool PF, bool WF, bool Silo>
  void launch_gather(bool advance);
  template <bool PF, bool WF>
  void launch_gather_of_scene(bool advance);
  // This step's forces, closing kick, and the next step's opening kick and drift, in one pass.
  template <bool PF, bool WF, bool Silo>
  void launch_gather_drift();
  void launch_kick_drift();  // the opening kick and drift of the step about to be computed
  void finish_step(bool fuse_next_drift);  // the pair pass, then the gather (fused or not)

  ExecSpace exec_;
  // The grains; the arrays may hold more than p_.count (room for insertions).
  Particles p_, scratch_;
  mutable Particles snapshot_stage_;  // one replica's block, for its snapshot
  // Grains on their way in (upload_grains), kept with their host mirrors: a fill's batches
  // then allocate nothing.
  struct UploadStage {
    Particles grains;
    StateView::HostMirror x, v, w;
    StateScalarView::HostMirror r;
    ScalarView::HostMirror inv_mass, inv_inertia;
    IdView::HostMirror id;
  } upload_;
  // One replica's ids, and positions and velocities side by side, for motion(); kept.
  mutable GrainRows motion_rows_{"silodem::motion"};
  // The grains relocate() moves; kept, since an ensemble re-injects at most chunk ends, and an
  // allocation there costs a device sync.
  GrainRows relocation_rows_{"silodem::relocation"};
  NeighborList list_, old_list_;
  PairForceBuffers pair_buffers_;
  CellBins bins_;
  CellGrid grid_;
  PeriodicBox box_;
  WallSet walls_;
  std::vector<Replica> rep_;
  ReplicaTable physics_;
  RebuildFlags rebuild_due_;
  RebuildFlags::host_mirror_type rebuild_due_host_;  // kept: a rebuild allocates nothing
  IndexView due_list_;                               // the due replicas' indices
  IndexView::host_mirror_type due_list_host_;
  ReplicaBlocks blocks_;  // Replica::begin and count, on the device
  ReplicaBlocks::host_mirror_type blocks_host_;
  Kokkos::View<real*, MemSpace> replica_drift_;  // replica_displacements2, on the device
  Kokkos::View<real*, MemSpace>::host_mirror_type replica_drift_host_;
  std::vector<double> replica_drift_seen_;
  bool pair_friction_ = true, wall_friction_ = true, periodic_ = false;
  Vec3 domain_min_{0, 0, 0}, domain_max_{0, 0, 0};
  real skin_ = 0, max_radius_ = 0;
  long rebuild_every_ = 0;  // SystemSpec::rebuild_every
  long steps_ = 0, rebuilds_ = 0;
  std::vector<int> wall_scene_index_;  // WallSet order (of one replica) -> SystemSpec::walls order
  bool silo_ = false;
  SiloHooks hooks_;
  ContactPeakWatch peak_;  // allocated with the silo
  StabilitySpec stability_;
  DeepContactWatch deep_;
  Kokkos::View<DriftWatch, MemSpace> drift_watch_;
  Kokkos::View<DriftWatch, MemSpace>::host_mirror_type drift_seen_;
  Kokkos::View<DriftExtremes, MemSpace> drift_extremes_;  // the reduction's target, unread
  bool drift_fresh_ = true;                               // the watch was read after the last drift
  long list_check_max_ = 50, late_rebuilds_ = 0, looks_ = 0;
  DriftFusion drift_fusion_ = DriftFusion::automatic;
  // Steps to the next look at the drift watch, carried from one advance() to the next: a call
  // that follows only reads needs no look of its own. Whatever moves grains or changes how
  // fast they may go (look_soon) sets it to the coming step.
  long until_look_ = 1;
  void look_soon() { until_look_ = 1; }
  LaunchShape shape_;  // of the pair and gather passes
  // Host backends: each thread's grains in the pair pass and in the gather, balanced by time.
  ThreadRanges pair_ranges_, gather_ranges_;
  // Every replica's silo counters as last read back. A protocol's look reads them twice
  // (re-injection, then the crossings), and the protocols whose chunks end at the same step
  // all look: one copy serves them. Stale once the device may have changed them (a step, a
  // restore).
  mutable CounterView::host_mirror_type counters_seen_;
  mutable bool counters_seen_valid_ = false;
  std::vector<ReplicaFailure> failures_;  // not yet thrown
  // Kinetic + elastic energy at the last check (none yet while the engine is being built).
  double energy_reference_ = std::numeric_limits<double>::infinity();
  bool energy_reference_stale_ = false;  // ensembles: take it at the next check
};

}  // namespace silodem
