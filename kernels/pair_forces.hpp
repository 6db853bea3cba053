// Grain-grain contacts: a flat loop over the slots of the half neighbour list that applies the
// contact law and leaves, per slot, the force and torques the pair exerts. Each grain then
// gathers its slots in a fixed order (wall_forces.hpp): no atomics, no per-thread copies, and
// results that do not depend on the thread count.
#pragma once

#include "cell_grid.hpp"
#include "contact_law.hpp"
#include "contact_peak.hpp"
#include "deep_contact.hpp"
#include "neighbor_list.hpp"
#include "particles.hpp"
#include "replicas.hpp"

namespace silodem {

// What each listed pair exerts, per slot (zero for a pair that does not touch).
struct PairForceBuffers {
  // Per slot, or with the pass by owner per reverse position (the partner's gather then reads
  // its slots in a row, not scattered over the owners' slots).
  VectorView force;           // on the owner; the partner gets the opposite
  VectorView owner_torque;    // empty without friction or with the pass by owner
  VectorView partner_torque;  // empty without friction
  // The pass by owner (host backends): per grain, its weight plus what its own slots exert,
  // summed as the gather would sum them (in `real`, each slot rounded to its storage first).
  Kokkos::View<real*[3], MemSpace> owned_force, owned_torque;

  void reserve_owned(int grains, bool friction) {
    if (static_cast<int>(owned_force.extent(0)) < grains)
      owned_force = Kokkos::View<real* [3], MemSpace>(
          Kokkos::view_alloc(Kokkos::WithoutInitializing, "silodem::owned_force"),
          grown_extent(owned_force.extent(0), grains));
    if (friction && static_cast<int>(owned_torque.extent(0)) < grains)
      owned_torque = Kokkos::View<real* [3], MemSpace>(
          Kokkos::view_alloc(Kokkos::WithoutInitializing, "silodem::owned_torque"),
          grown_extent(owned_torque.extent(0), grains));
  }

  // by_owner: the pass by owner, which sums the owner's torque itself and stores none.
  void reserve(int capacity, bool friction, bool by_owner) {
    if (static_cast<int>(force.extent(0)) < capacity)
      force = VectorView(Kokkos::view_alloc(Kokkos::WithoutInitializing, "silodem::pair_force"),
                         capacity);
    if (friction && static_cast<int>(partner_torque.extent(0)) < capacity) {
      if (!by_owner)
        owner_torque = VectorView(
            Kokkos::view_alloc(Kokkos::WithoutInitializing, "silodem::pair_owner_torque"),
            capacity);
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

// The separation of a listed pair, and whether it touches.
struct PairSeparation {
  Vec3 d;  // from j to i, minimum image
  real r2, reach;
  KOKKOS_FORCEINLINE_FUNCTION bool touching() const { return r2 < reach * reach; }
};

template <bool Periodic>
KOKKOS_FORCEINLINE_FUNCTION PairSeparation pair_separation(const PeriodicBox& box, Vec3 xi, Vec3 xj,
                                                           real ri, real rj) {
  PairSeparation q;
  q.d = xi - xj;
  if constexpr (Periodic) q.d = box.minimum_image(q.d);
  q.r2 = norm2(q.d);
  q.reach = ri + rj;
  return q;
}

// The contact of a touching pair; the velocities are read only once it is known to touch.
KOKKOS_FORCEINLINE_FUNCTION void pair_kinematics(const PairSeparation& q, real ri, real rj, Vec3 vi,
                                                 Vec3 vj, Vec3 wi, Vec3 wj, PairContact& c) {
  const real dist = Kokkos::sqrt(q.r2);
  c.n = (1.0 / dist) * q.d;
  c.overlap = q.reach - dist;
  c.arm_i = ri - 0.5 * c.overlap;
  c.arm_j = rj - 0.5 * c.overlap;
  c.v_rel = vi - vj - cross(c.arm_i * wi + c.arm_j * wj, c.n);
}

template <bool Periodic>
KOKKOS_FORCEINLINE_FUNCTION bool pair_contact(const PeriodicBox& box, Vec3 xi, Vec3 xj, real ri,
                                              real rj, Vec3 vi, Vec3 vj, Vec3 wi, Vec3 wj,
                                              PairContact& c) {
  const PairSeparation q = pair_separation<Periodic>(box, xi, xj, ri, rj);
  if (!q.touching()) return false;
  pair_kinematics(q, ri, rj, vi, vj, wi, wj, c);
  return true;
}

// What one touching slot gives its owner, as the gather reads it back from storage.
struct OwnerShare {
  Vec3 force, torque;
};

template <bool Friction, bool Periodic>
struct PairForces {
  Particles p;
  NeighborList list;
  PairForceBuffers out;
  ReplicaTable replicas;
  PeriodicBox box;
  bool advance_springs;  // false: forces at this instant, no spring moves (dt = 0)
  DeepContactWatch deep;
  ContactPeakWatch peak;

  // Grain i's side of its slots, read once per owner in the pass by owner.
  struct Owner {
    int i, rep;
    real r;
    stored_real inv_m;  // as stored: m_eff adds the two in their storage type, as before
    Vec3 x, v, w;
  };
  KOKKOS_FORCEINLINE_FUNCTION Owner owner(const int i, const int rep) const {
    return {i,
            rep,
            static_cast<real>(p.radius(i)),
            p.inv_mass(i),
            load(p.position, i),
            load(p.velocity, i),
            load(p.angular_velocity, i)};
  }

  // Slot s of owner o: stores the force and the partner's torque, keeps the spring, and
  // returns the owner's share as stored (the owner's torque is stored too unless ByOwner).
  template <bool ByOwner>
  KOKKOS_FORCEINLINE_FUNCTION OwnerShare slot(const int s, const Owner& o,
                                              const ReplicaPhysics& rp) const {
    const int j = list.partners(s);
    const real rj = p.radius(j);
    PairContact c;
    // Where the partner's gather reads this slot.
    const int k = ByOwner ? list.reverse_position(s) : s;
    const PairSeparation q = pair_separation<Periodic>(box, o.x, load(p.position, j), o.r, rj);
    if (!q.touching()) {
      store(out.force, k, Vec3{0, 0, 0});
      if constexpr (Friction) {
        if constexpr (!ByOwner) store(out.owner_torque, s, Vec3{0, 0, 0});
        store(out.partner_torque, k, Vec3{0, 0, 0});
        // The contact has opened (or never closed): its history is gone. Written only when
        // there is something to erase: most listed pairs that do not touch never did.
        if (list.tangential_spring(s, 0) != 0 || list.tangential_spring(s, 1) != 0 ||
            list.tangential_spring(s, 2) != 0)
          store(list.tangential_spring, s, Vec3{0, 0, 0});
      }
      return {{0, 0, 0}, {0, 0, 0}};
    }
    pair_kinematics(q, o.r, rj, o.v, load(p.velocity, j), o.w, load(p.angular_velocity, j), c);
    deep.check(c.overlap, o.r < rj ? o.r : rj, o.i, j);
    const real r_eff = o.r * rj / (o.r + rj);
    const real m_eff = 1.0 / (o.inv_m + p.inv_mass(j));
    Vec3 spring{0, 0, 0};
    if constexpr (Friction) spring = load(list.tangential_spring, s);
    const HertzMindlin<Friction> law(rp.pair_law);
    const ContactForce cf =
        law(c.overlap, c.n, c.v_rel, r_eff, m_eff, spring, advance_springs ? rp.dt : real(0));
    if (rp.perturbing) {
      const real inv_mj = p.inv_mass(j);
      peak.see(o.rep, c.overlap, o.r < rj ? o.r : rj, cf.fn,
               o.inv_m > inv_mj ? real(o.inv_m) : real(inv_mj));
    }
    // The owner's share rounded through storage, as the gather would read it.
    OwnerShare share{as_stored(cf.normal + cf.tangential), {0, 0, 0}};
    store(out.force, k, cf.normal + cf.tangential);
    if constexpr (Friction) {
      // The law may rotate or cap the spring; a look at this instant must leave it as it was.
      if (advance_springs) store(list.tangential_spring, s, spring);
      const Vec3 nxt = cross(c.n, cf.tangential);
      store(out.partner_torque, k, -c.arm_j * nxt);
      if constexpr (ByOwner)
        share.torque = as_stored(-c.arm_i * nxt);
      else
        store(out.owner_torque, s, -c.arm_i * nxt);
    }
    return share;
  }

  // One slot per work item: the device's layout (each slot its own thread).
  KOKKOS_INLINE_FUNCTION void operator()(const int s) const {
    const int i = list.owners(s);
    const int rep = p.replica(i);
    const ReplicaPhysics& rp = replicas(rep);
    if (!rp.active) return;  // its gather is skipped too: the slot is not read
    slot<false>(s, owner(i, rep), rp);
  }
};

// The same pass with one owner per work item (host backends): the owner's side is read once,
// and its share is summed here, from its weight and in slot order, exactly as the gather sums
// the slots (GatherAndKick then starts from the sum), so the owner's force and torque never
// go through per-slot storage.
template <bool Friction, bool Periodic>
struct PairForcesByOwner {
  PairForces<Friction, Periodic> k;

  KOKKOS_INLINE_FUNCTION void operator()(const int i) const {
    const int rep = k.p.replica(i);
    const ReplicaPhysics& rp = k.replicas(rep);
    if (!rp.active) return;
    const auto o = k.owner(i, rep);
    const real inv_m = o.inv_m;
    Vec3 f = real(1.0 / inv_m) * rp.gravity, t{0, 0, 0};
    for (int s = k.list.offsets(i); s < k.list.offsets(i + 1); ++s) {
      const OwnerShare share = k.template slot<true>(s, o, rp);
      f += share.force;
      if constexpr (Friction) t += share.torque;
    }
    store(k.out.owned_force, i, f);
    if constexpr (Friction) store(k.out.owned_torque, i, t);
  }
};

}  // namespace silodem
