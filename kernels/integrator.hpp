// Velocity-Verlet translation and rotation (spheres need no orientation).
#pragma once

#include "neighbor_list.hpp"
#include "pair_forces.hpp"
#include "particles.hpp"
#include "silo_hooks.hpp"
#include "wall_forces.hpp"

namespace silodem {

// Opening half-kick and drift of velocity Verlet. Returns the largest squared displacement
// since the last list build, so the skin criterion costs no pass of its own. With Silo, the
// drift also imposes the perturbation velocities and feeds the protocol's counters.
template <bool Silo>
struct KickDrift {
  Particles p;
  ReplicaTable replicas;
  SiloHooks silo;
  DeepContactWatch deep;

  // An infinite displacement stands for "a force pass saw a contact too deep" (deep_contact.hpp):
  // the host then runs the blow-up check at once.
  KOKKOS_INLINE_FUNCTION void operator()(const int i, real& max_d2) const {
    if (i == 0 && deep.seen.data() != nullptr && deep.seen() != DeepContactWatch::none)
      max_d2 = Kokkos::Experimental::infinity_v<real>;
    const int rep = p.replica(i);
    const ReplicaPhysics& rp = replicas(rep);
    if (!rp.active) return;
    const real dt = rp.dt;
    const real half_dt = 0.5 * dt;
    const real inv_m = p.inv_mass(i);
    Vec3 v = load(p.velocity, i) + (half_dt * inv_m) * load(p.force, i);
    Vec3 w = load(p.angular_velocity, i) + (half_dt * p.inv_inertia(i)) * load(p.torque, i);
    const Vec3 x_old = load(p.position, i);
    if constexpr (Silo) silo.perturbed(rep, x_old, p.id(i), v);
    const Vec3 x = x_old + dt * v;
    if constexpr (Silo) silo.crossings(rep, p.id(i), x_old.z, x.z);
    store(p.velocity, i, v);
    store(p.angular_velocity, i, w);
    store(p.position, i, x);
    const real d2 = norm2(x - load(p.position_at_build, i));
    if (d2 > max_d2) max_d2 = d2;
  }
};

// The force on each grain, assembled in a fixed order: gravity, the pairs it owns, the pairs
// where it is the partner, its walls. Then the closing half-kick. One work item per grain.
template <bool PairFriction, bool WallFriction>
struct GatherAndKick {
  Particles p;
  NeighborList list;
  PairForceBuffers pairs;
  WallContacts<WallFriction> walls;
  ReplicaTable replicas;
  bool kick;  // false: a force evaluation without the closing half-kick

  KOKKOS_INLINE_FUNCTION void operator()(const int i) const {
    const int rep = p.replica(i);
    const ReplicaPhysics& rp = replicas(rep);
    if (!rp.active) return;
    const Vec3 x = load(p.position, i), v = load(p.velocity, i),
               omega = load(p.angular_velocity, i);
    const real inv_m = p.inv_mass(i);
    const real m = 1.0 / inv_m;
    Vec3 f = m * rp.gravity, t{0, 0, 0};
    for (int s = list.offsets(i); s < list.offsets(i + 1); ++s) {
      f += load(pairs.force, s);
      if constexpr (PairFriction) t += load(pairs.owner_torque, s);
    }
    for (int k = list.reverse_offsets(i); k < list.reverse_offsets(i + 1); ++k) {
      const int s = list.reverse_slots(k);
      f -= load(pairs.force, s);
      if constexpr (PairFriction) t += load(pairs.partner_torque, s);
    }
    walls(i, rep, x, v, omega, p.radius(i), m, f, t);
    store(p.force, i, f);
    store(p.torque, i, t);
    if (kick) {
      const real half_dt = 0.5 * rp.dt;
      store(p.velocity, i, v + (half_dt * inv_m) * f);
      store(p.angular_velocity, i, omega + (half_dt * p.inv_inertia(i)) * t);
    }
  }
};

}  // namespace silodem
