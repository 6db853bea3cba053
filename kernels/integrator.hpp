// Velocity-Verlet translation and rotation (spheres need no orientation).
#pragma once

#include "launch_shape.hpp"
#include "neighbor_list.hpp"
#include "pair_forces.hpp"
#include "particles.hpp"
#include "silo_hooks.hpp"
#include "wall_forces.hpp"

namespace silodem {

// One drift's extremes over the grains.
struct DriftExtremes {
  real displacement2;  // largest squared displacement since the list's build
  real speed2;         // largest squared speed
};

// What the drifts since the host last looked tell it about the list (Engine::advance reads it
// every few steps, not every step).
struct DriftWatch {
  DriftExtremes latest{0, 0};  // the last drift
  // Largest squared displacement of the drifts before the last one since the host looked:
  // beyond half the skin (squared), a step ran on a list that was due, a late rebuild.
  // Infinite: a force pass saw a contact too deep (deep_contact.hpp).
  real worst_before_latest = 0;
};

// Opening half-kick and drift of velocity Verlet. Reduces the largest displacement since the
// last list build and the largest speed, and folds them into a DriftWatch on the device, so
// the skin criterion costs no pass of its own and no readback. With Silo, the opening kick
// also takes its half of the perturbation's drive and the drift feeds the protocol's counters.
template <bool Silo>
struct KickDrift {
  using value_type = DriftExtremes;
  Particles p;
  ReplicaTable replicas;
  SiloHooks silo;
  DeepContactWatch deep;
  Kokkos::View<DriftWatch, MemSpace> watch;
  bool fresh;  // the host read the watch after the last drift: start a new worst

  KOKKOS_INLINE_FUNCTION void init(DriftExtremes& m) const {
    m.displacement2 = 0;
    m.speed2 = 0;
  }
  KOKKOS_INLINE_FUNCTION void join(DriftExtremes& m, const DriftExtremes& o) const {
    if (o.displacement2 > m.displacement2) m.displacement2 = o.displacement2;
    if (o.speed2 > m.speed2) m.speed2 = o.speed2;
  }
  // Runs once on the reduced value, where it lives (on the device for CUDA).
  KOKKOS_INLINE_FUNCTION void final(DriftExtremes& m) const {
    DriftWatch& w = watch();
    const real before = w.latest.displacement2;
    w.worst_before_latest =
        fresh ? real(0) : (before > w.worst_before_latest ? before : w.worst_before_latest);
    w.latest = m;
  }

  KOKKOS_INLINE_FUNCTION void operator()(const int i, DriftExtremes& m) const {
    if (i == 0 && deep.seen.data() != nullptr && deep.seen() != DeepContactWatch::none)
      m.displacement2 = Kokkos::Experimental::infinity_v<real>;
    const int rep = p.replica(i);
    const ReplicaPhysics& rp = replicas(rep);
    if (!rp.active) return;
    const real dt = rp.dt;
    const real half_dt = 0.5 * dt;
    const real inv_m = p.inv_mass(i);
    Vec3 v = load(p.velocity, i) + (half_dt * inv_m) * load(p.force, i);
    Vec3 w = load(p.angular_velocity, i) + (half_dt * p.inv_inertia(i)) * load(p.torque, i);
    const Vec3 x_old = load(p.position, i);
    // The replica's own flag first: no look at its region while it is not perturbed.
    if constexpr (Silo)
      if (rp.perturbing) silo.drive(rep, x_old, p.id(i), half_dt, rp.gravity, v);
    const Vec3 x = x_old + dt * v;
    if constexpr (Silo) silo.crossings(rep, p.id(i), x_old.z, x.z);
    store(p.velocity, i, v);
    store(p.angular_velocity, i, w);
    store(p.position, i, x);
    const real d2 = norm2(x - load(p.position_at_build, i));
    if (d2 > m.displacement2) m.displacement2 = d2;
    const real v2 = norm2(v);
    if (v2 > m.speed2) m.speed2 = v2;
  }
};

// A grain's force and torque as the lanes that share it add them up.
struct ForceTorque {
  Vec3 f{0, 0, 0}, t{0, 0, 0};
  KOKKOS_INLINE_FUNCTION ForceTorque& operator+=(const ForceTorque& o) {
    f += o.f;
    t += o.t;
    return *this;
  }
};

// The force on each grain, assembled in a fixed order: gravity, the pairs it owns, the pairs
// where it is the partner, its walls. Then the closing half-kick, with Silo its half of the
// perturbation's drive. One work item per grain.
template <bool PairFriction, bool WallFriction, bool Silo>
struct GatherAndKick {
  Particles p;
  NeighborList list;
  PairForceBuffers pairs;
  WallContacts<WallFriction> walls;
  ReplicaTable replicas;
  bool kick;  // false: a force evaluation without the closing half-kick
  // With Silo: step = the step whose opening kick follows this closing kick (the drive's key).
  SiloHooks silo;
  // The pair pass ran by owner (PairForcesByOwner): a grain's weight and own slots are summed
  // already, in pairs.owned_force and owned_torque, and its reverse slots lie in a row.
  bool owned_sums = false;

  // What the gather reads of grain i itself, read once.
  struct Grain {
    int rep;
    Vec3 x, v, omega;
    real inv_m, m;
  };
  KOKKOS_FORCEINLINE_FUNCTION Grain grain(const int i) const {
    const real inv_m = p.inv_mass(i);
    return {p.replica(i), load(p.position, i), load(p.velocity, i), load(p.angular_velocity, i),
            inv_m,        real(1.0 / inv_m)};
  }

  KOKKOS_INLINE_FUNCTION void operator()(const int i) const {
    const ReplicaPhysics& rp = replicas(p.replica(i));
    if (!rp.active) return;
    const Grain g = grain(i);
    Vec3 f, t{0, 0, 0};
    if (owned_sums) {
      f = load(pairs.owned_force, i);
      if constexpr (PairFriction) t = load(pairs.owned_torque, i);
    } else {
      f = g.m * rp.gravity;
      for (int s = list.offsets(i); s < list.offsets(i + 1); ++s) {
        f += load(pairs.force, s);
        if constexpr (PairFriction) t += load(pairs.owner_torque, s);
      }
    }
    for (int k = list.reverse_offsets(i); k < list.reverse_offsets(i + 1); ++k) {
      // The pass by owner stored them in reverse order: read in a row.
      const int s = owned_sums ? k : list.reverse_slots(k);
      f -= load(pairs.force, s);
      if constexpr (PairFriction) t += load(pairs.partner_torque, s);
    }
    walls(i, g.rep, g.x, g.v, g.omega, p.radius(i), g.m, f, t);
    finish(i, rp, g, f, t);
  }

  // The same sums with a grain's owned slots, reverse slots and wall features shared among
  // the vector lanes of `member` (a small system fills more of a GPU, and each lane's chain
  // of dependent loads is shorter). The lanes' sums meet in a fixed tree, so the order
  // depends on the lane count alone. False for a frozen replica's grain; every lane gets `g`
  // and the sums, and one of them then calls finish().
  KOKKOS_INLINE_FUNCTION bool gather_lanes(const TeamMember& member, const int i, Grain& g,
                                           ForceTorque& sum) const {
    if (!replicas(p.replica(i)).active) return false;
    g = grain(i);
    const real r = p.radius(i);
    const int own = list.offsets(i), n_own = list.offsets(i + 1) - own;
    const int rev = list.reverse_offsets(i), n_rev = list.reverse_offsets(i + 1) - rev;
    const int n = n_own + n_rev + walls.walls.feature_count();
    Kokkos::parallel_reduce(
        Kokkos::ThreadVectorRange(member, n),
        [&](const int k, ForceTorque& a) {
          if (k < n_own) {
            a.f += load(pairs.force, own + k);
            if constexpr (PairFriction) a.t += load(pairs.owner_torque, own + k);
          } else if (k < n_own + n_rev) {
            const int s = list.reverse_slots(rev + k - n_own);
            a.f -= load(pairs.force, s);
            if constexpr (PairFriction) a.t += load(pairs.partner_torque, s);
          } else {
            walls.feature(i, g.rep, k - n_own - n_rev, g.x, g.v, g.omega, r, g.m, a.f, a.t);
          }
        },
        sum);
    return true;
  }

  KOKKOS_INLINE_FUNCTION void finish(const int i, const Grain& g, const ForceTorque& sum) const {
    const ReplicaPhysics& rp = replicas(g.rep);
    finish(i, rp, g, g.m * rp.gravity + sum.f, sum.t);
  }

  KOKKOS_INLINE_FUNCTION void finish(const int i, const ReplicaPhysics& rp, const Grain& g, Vec3 f,
                                     Vec3 t) const {
    store(p.force, i, f);
    store(p.torque, i, t);
    if (kick) {
      const real half_dt = 0.5 * rp.dt;
      Vec3 v = g.v + (half_dt * g.inv_m) * f;
      // At the position the opening kick of the next step will see: the same decision.
      if constexpr (Silo)
        if (rp.perturbing) silo.drive(g.rep, g.x, p.id(i), half_dt, rp.gravity, v);
      store(p.velocity, i, v);
      store(p.angular_velocity, i, g.omega + (half_dt * p.inv_inertia(i)) * t);
    }
  }
};

// GatherAndKick with `lanes` vector lanes per grain, one grain per team thread:
// TeamPolicy(ceil(count / team_size), team_size, lanes).
template <bool PairFriction, bool WallFriction, bool Silo>
struct GatherAndKickLanes {
  GatherAndKick<PairFriction, WallFriction, Silo> gather;
  int count;

  KOKKOS_INLINE_FUNCTION void operator()(const TeamMember& member) const {
    const int i = team_thread_index(member);
    if (i >= count) return;
    typename GatherAndKick<PairFriction, WallFriction, Silo>::Grain g;
    ForceTorque sum;
    if (!gather.gather_lanes(member, i, g, sum)) return;
    Kokkos::single(Kokkos::PerThread(member), [&]() { gather.finish(i, g, sum); });
  }
};

// The closing half-kick of one step and the opening half-kick and drift of the next in one
// pass. After the pair pass, each grain's gather, kick and drift read and write that grain
// alone, so no barrier is needed between them, and the arithmetic is that of the two passes
// apart (each value goes through its storage type in between): the same trajectory to the
// bit with one launch less per step (tested).
template <bool PairFriction, bool WallFriction, bool Silo>
struct GatherKickDrift {
  using value_type = DriftExtremes;
  GatherAndKick<PairFriction, WallFriction, Silo> gather;
  KickDrift<Silo> drift;

  KOKKOS_INLINE_FUNCTION void init(DriftExtremes& m) const { drift.init(m); }
  KOKKOS_INLINE_FUNCTION void join(DriftExtremes& m, const DriftExtremes& o) const {
    drift.join(m, o);
  }
  KOKKOS_INLINE_FUNCTION void final(DriftExtremes& m) const { drift.final(m); }
  KOKKOS_INLINE_FUNCTION void operator()(const int i, DriftExtremes& m) const {
    gather(i);
    drift(i, m);
  }
};

// GatherKickDrift with `lanes` vector lanes per grain (as GatherAndKickLanes); one lane
// finishes the grain and drifts it.
template <bool PairFriction, bool WallFriction, bool Silo>
struct GatherKickDriftLanes {
  using value_type = DriftExtremes;
  GatherKickDrift<PairFriction, WallFriction, Silo> k;
  int count;

  KOKKOS_INLINE_FUNCTION void init(DriftExtremes& m) const { k.init(m); }
  KOKKOS_INLINE_FUNCTION void join(DriftExtremes& m, const DriftExtremes& o) const { k.join(m, o); }
  KOKKOS_INLINE_FUNCTION void final(DriftExtremes& m) const { k.final(m); }
  KOKKOS_INLINE_FUNCTION void operator()(const TeamMember& member, DriftExtremes& m) const {
    const int i = team_thread_index(member);
    if (i >= count) return;
    typename GatherAndKick<PairFriction, WallFriction, Silo>::Grain g;
    ForceTorque sum;
    const bool active = k.gather.gather_lanes(member, i, g, sum);
    // The team's reduction value is shared by the lanes of a thread: one of them updates it.
    Kokkos::single(Kokkos::PerThread(member), [&]() {
      if (active) k.gather.finish(i, g, sum);
      k.drift(i, m);
    });
  }
};

}  // namespace silodem
