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
  HertzMindlin<Friction> law;
  PeriodicBox box;
  real dt;
  DeepContactWatch deep;

  KOKKOS_INLINE_FUNCTION void operator()(const int s) const {
    const int i = list.owners(s), j = list.partners(s);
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
    deep.check(c.overlap, ri < rj ? ri : rj, p.id(i), p.id(j));
    const real r_eff = ri * rj / (ri + rj);
    const real m_eff = 1.0 / (p.inv_mass(i) + p.inv_mass(j));
    Vec3 spring{0, 0, 0};
    if constexpr (Friction) spring = load(list.tangential_spring, s);
    const ContactForce cf = law(c.overlap, c.n, c.v_rel, r_eff, m_eff, spring, dt);
    store(out.force, s, cf.normal + cf.tangential);
    if constexpr (Friction) {
      store(list.tangential_spring, s, spring);
      const Vec3 nxt = cross(c.n, cf.tangential);
      store(out.owner_torque, s, -c.arm_i * nxt);
      store(out.partner_torque, s, -c.arm_j * nxt);
    }
  }
};

// The same pass for CPUs, W slots at a time: the inputs of W pairs are gathered into small
// arrays, then the geometry and the contact law run over the W lanes without branches (a pair
// that does not touch has zero overlap and is masked at the end), so the compiler can put the
// lanes on SIMD registers. One slot at a time, the chain of square roots and divisions of a
// touching pair leaves the core waiting; here W chains run side by side. Results equal those of
// PairForces up to the fused multiply-adds the compiler may form differently (tested).
template <bool Friction, bool Periodic, int W>
struct PairForceLanes {
  PairForces<Friction, Periodic> one;  // for the ragged end of the list
  int pairs;

  KOKKOS_INLINE_FUNCTION void operator()(const int chunk) const {
    const int s0 = chunk * W;
    if (s0 + W > pairs) {
      for (int s = s0; s < pairs; ++s) one(s);
      return;
    }
    const Particles& p = one.p;
    const NeighborList& list = one.list;
    real dx[W], dy[W], dz[W], ri[W], rj[W], im[W];
    real vx[W], vy[W], vz[W], wix[W], wiy[W], wiz[W], wjx[W], wjy[W], wjz[W];
    real sx[W], sy[W], sz[W];
    for (int l = 0; l < W; ++l) {
      const int i = list.owners(s0 + l), j = list.partners(s0 + l);
      Vec3 d = load(p.position, i) - load(p.position, j);
      if constexpr (Periodic) d = one.box.minimum_image(d);
      dx[l] = d.x, dy[l] = d.y, dz[l] = d.z;
      ri[l] = p.radius(i), rj[l] = p.radius(j);
      im[l] = p.inv_mass(i) + p.inv_mass(j);
      const Vec3 v = load(p.velocity, i) - load(p.velocity, j);
      vx[l] = v.x, vy[l] = v.y, vz[l] = v.z;
      wix[l] = p.angular_velocity(i, 0), wiy[l] = p.angular_velocity(i, 1);
      wiz[l] = p.angular_velocity(i, 2);
      wjx[l] = p.angular_velocity(j, 0), wjy[l] = p.angular_velocity(j, 1);
      wjz[l] = p.angular_velocity(j, 2);
      if constexpr (Friction) {
        sx[l] = list.tangential_spring(s0 + l, 0), sy[l] = list.tangential_spring(s0 + l, 1);
        sz[l] = list.tangential_spring(s0 + l, 2);
      } else {
        sx[l] = sy[l] = sz[l] = 0;
      }
    }
    real fx[W], fy[W], fz[W], tix[W], tiy[W], tiz[W], tjx[W], tjy[W], tjz[W], too_deep[W];
    const real max_overlap = one.deep.max_overlap;
    // (g++ 12 vectorises this loop as written; under `omp simd` it keeps the Vec3 temporaries
    // in memory and gives up.)
#pragma GCC ivdep
    for (int l = 0; l < W; ++l) {
      const Vec3 d{dx[l], dy[l], dz[l]};
      const real r2 = norm2(d);
      const real rs = ri[l] + rj[l];
      const real touching = r2 < rs * rs ? 1.0 : 0.0;
      const real dist = Kokkos::sqrt(r2);
      const Vec3 n = (1.0 / dist) * d;
      const real overlap = touching * (rs - dist);
      too_deep[l] = overlap > max_overlap * (ri[l] < rj[l] ? ri[l] : rj[l]) ? 1.0 : 0.0;
      const real arm_i = ri[l] - 0.5 * overlap, arm_j = rj[l] - 0.5 * overlap;
      const Vec3 wi{wix[l], wiy[l], wiz[l]}, wj{wjx[l], wjy[l], wjz[l]};
      const Vec3 v_rel = Vec3{vx[l], vy[l], vz[l]} - cross(arm_i * wi + arm_j * wj, n);
      const real r_eff = ri[l] * rj[l] / rs;
      const real m_eff = 1.0 / im[l];
      Vec3 spring{sx[l], sy[l], sz[l]};
      const ContactForce cf = one.law(overlap, n, v_rel, r_eff, m_eff, spring, one.dt);
      const Vec3 f = touching * (cf.normal + cf.tangential);
      fx[l] = f.x, fy[l] = f.y, fz[l] = f.z;
      spring = touching * spring;
      sx[l] = spring.x, sy[l] = spring.y, sz[l] = spring.z;
      const Vec3 nxt = touching * cross(n, cf.tangential);
      tix[l] = -arm_i * nxt.x, tiy[l] = -arm_i * nxt.y, tiz[l] = -arm_i * nxt.z;
      tjx[l] = -arm_j * nxt.x, tjy[l] = -arm_j * nxt.y, tjz[l] = -arm_j * nxt.z;
    }
    for (int l = 0; l < W; ++l) {
      const int s = s0 + l;
      if (too_deep[l] != 0 && one.deep.seen.data() != nullptr)
        Kokkos::atomic_min(&one.deep.seen(),
                           DeepContactWatch::key(p.id(list.owners(s)), p.id(list.partners(s))));
      store(one.out.force, s, Vec3{fx[l], fy[l], fz[l]});
      if constexpr (Friction) {
        store(list.tangential_spring, s, Vec3{sx[l], sy[l], sz[l]});
        store(one.out.owner_torque, s, Vec3{tix[l], tiy[l], tiz[l]});
        store(one.out.partner_torque, s, Vec3{tjx[l], tjy[l], tjz[l]});
      }
    }
  }
};

}  // namespace silodem
