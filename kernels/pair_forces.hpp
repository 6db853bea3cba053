// Grain-grain contacts: a flat loop over the slots of the half neighbour list that applies the
// contact law and leaves, per slot, the force and torques the pair exerts. Each grain then
// gathers its slots in a fixed order (wall_forces.hpp): no atomics, no per-thread copies, and
// results that do not depend on the thread count.
#pragma once

#include "cell_grid.hpp"
#include "contact_law.hpp"
#include "deep_contact.hpp"
#include "neighbor_list.hpp"
#include "particles.hpp"
#include "replicas.hpp"

namespace silodem {

// What each listed pair exerts, per slot (zero for a pair that does not touch).
struct PairForceBuffers {
  VectorView force;           // on the owner; the partner gets the opposite
  VectorView owner_torque;    // empty without friction
  VectorView partner_torque;  // empty without friction

  void reserve(int capacity, bool friction) {
    if (static_cast<int>(force.extent(0)) < capacity)
      force = VectorView(Kokkos::view_alloc(Kokkos::WithoutInitializing, "silodem::pair_force"),
                         capacity);
    if (friction && static_cast<int>(owner_torque.extent(0)) < capacity) {
      owner_torque = VectorView(
          Kokkos::view_alloc(Kokkos::WithoutInitializing, "silodem::pair_owner_torque"), capacity);
      partner_torque = VectorView(
          Kokkos::view_alloc(Kokkos::WithoutInitializing, "silodem::pair_partner_torque"),
          capacity);
    }
  }
};

// Geometry and kinematics of one grain-grain contact seen from grain i.
struct PairContact {
  real overlap;
  Vec3 n;             // unit, from j towards i
  real arm_i, arm_j;  // centre to contact point
  Vec3 v_rel;         // contact point of i relative to that of j
};

template <bool Periodic>
KOKKOS_FORCEINLINE_FUNCTION bool pair_contact(const PeriodicBox& box, Vec3 xi, Vec3 xj, real ri,
                                              real rj, Vec3 vi, Vec3 vj, Vec3 wi, Vec3 wj,
                                              PairContact& c) {
  Vec3 d = xi - xj;
  if constexpr (Periodic) d = box.minimum_image(d);
  const real r2 = norm2(d);
  const real rs = ri + rj;
  if (r2 >= rs * rs) return false;
  const real dist = Kokkos::sqrt(r2);
  c.n = (1.0 / dist) * d;
  c.overlap = rs - dist;
  c.arm_i = ri - 0.5 * c.overlap;
  c.arm_j = rj - 0.5 * c.overlap;
  c.v_rel = vi - vj - cross(c.arm_i * wi + c.arm_j * wj, c.n);
  return true;
}

template <bool Friction, bool Periodic>
struct PairForces {
  Particles p;
  NeighborList list;
  PairForceBuffers out;
  ReplicaTable replicas;
  PeriodicBox box;
  bool advance_springs;  // false: forces at this instant, no spring moves (dt = 0)
  DeepContactWatch deep;

  KOKKOS_INLINE_FUNCTION void operator()(const int s) const {
    const int i = list.owners(s), j = list.partners(s);
    const ReplicaPhysics& rp = replicas(p.replica(i));
    if (!rp.active) return;  // its gather is skipped too: the slot is not read
    const real ri = p.radius(i), rj = p.radius(j);
    PairContact c;
    if (!pair_contact<Periodic>(box, load(p.position, i), load(p.position, j), ri, rj,
                                load(p.velocity, i), load(p.velocity, j),
                                load(p.angular_velocity, i), load(p.angular_velocity, j), c)) {
      store(out.force, s, Vec3{0, 0, 0});
      if constexpr (Friction) {
        store(out.owner_torque, s, Vec3{0, 0, 0});
        store(out.partner_torque, s, Vec3{0, 0, 0});
        // The contact has opened (or never closed): its history is gone. Written only when
        // there is something to erase: most listed pairs that do not touch never did.
        if (list.tangential_spring(s, 0) != 0 || list.tangential_spring(s, 1) != 0 ||
            list.tangential_spring(s, 2) != 0)
          store(list.tangential_spring, s, Vec3{0, 0, 0});
      }
      return;
    }
    deep.check(c.overlap, ri < rj ? ri : rj, i, j);
    const real r_eff = ri * rj / (ri + rj);
    const real m_eff = 1.0 / (p.inv_mass(i) + p.inv_mass(j));
    Vec3 spring{0, 0, 0};
    if constexpr (Friction) spring = load(list.tangential_spring, s);
    const HertzMindlin<Friction> law(rp.pair_law);
    const ContactForce cf =
        law(c.overlap, c.n, c.v_rel, r_eff, m_eff, spring, advance_springs ? rp.dt : real(0));
    store(out.force, s, cf.normal + cf.tangential);
    if constexpr (Friction) {
      store(list.tangential_spring, s, spring);
      const Vec3 nxt = cross(c.n, cf.tangential);
      store(out.owner_torque, s, -c.arm_i * nxt);
      store(out.partner_torque, s, -c.arm_j * nxt);
    }
  }
};

}  // namespace silodem
