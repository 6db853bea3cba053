// Grain-grain contacts: the loop over the half neighbour list that applies the contact law.
#pragma once

#include <Kokkos_ScatterView.hpp>

#include "cell_grid.hpp"
#include "contact_law.hpp"
#include "neighbor_list.hpp"
#include "particles.hpp"

namespace silodem {

using ForceScatter = decltype(Kokkos::Experimental::create_scatter_view(VectorView()));

// Geometry and kinematics of one grain-grain contact seen from grain i.
struct PairContact {
  real overlap;
  Vec3 n;            // unit, from j towards i
  real arm_i, arm_j;  // centre to contact point
  Vec3 v_rel;        // contact point of i relative to that of j
};

template <bool Periodic>
KOKKOS_INLINE_FUNCTION bool pair_contact(const PeriodicBox& box, Vec3 xi, Vec3 xj, real ri,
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
  ForceScatter force;
  ForceScatter torque;
  HertzMindlin<Friction> law;
  PeriodicBox box;
  real dt;

  KOKKOS_INLINE_FUNCTION void operator()(const int i) const {
    auto f = force.access();
    auto t = torque.access();
    const Vec3 xi = load(p.position, i), vi = load(p.velocity, i),
               wi = load(p.angular_velocity, i);
    const real ri = p.radius(i), mi = p.inv_mass(i);
    Vec3 fi{0, 0, 0}, ti{0, 0, 0};
    for (int s = list.offsets(i); s < list.offsets(i + 1); ++s) {
      const int j = list.partners(s);
      PairContact c;
      if (!pair_contact<Periodic>(box, xi, load(p.position, j), ri, p.radius(j), vi,
                                  load(p.velocity, j), wi, load(p.angular_velocity, j), c)) {
        if constexpr (Friction) {
          // The contact has opened (or never closed): its history is gone.
          if (list.tangential_spring(s, 0) != 0 || list.tangential_spring(s, 1) != 0 ||
              list.tangential_spring(s, 2) != 0)
            store(list.tangential_spring, s, Vec3{0, 0, 0});
        }
        continue;
      }
      const real rj = p.radius(j);
      const real r_eff = ri * rj / (ri + rj);
      const real m_eff = 1.0 / (mi + p.inv_mass(j));
      Vec3 spring{0, 0, 0};
      if constexpr (Friction) spring = load(list.tangential_spring, s);
      const ContactForce cf = law(c.overlap, c.n, c.v_rel, r_eff, m_eff, spring, dt);
      if constexpr (Friction) store(list.tangential_spring, s, spring);
      const Vec3 fij = cf.normal + cf.tangential;
      fi += fij;
      f(j, 0) -= fij.x;
      f(j, 1) -= fij.y;
      f(j, 2) -= fij.z;
      if constexpr (Friction) {
        const Vec3 nxt = cross(c.n, cf.tangential);
        ti -= c.arm_i * nxt;
        t(j, 0) -= c.arm_j * nxt.x;
        t(j, 1) -= c.arm_j * nxt.y;
        t(j, 2) -= c.arm_j * nxt.z;
      }
    }
    f(i, 0) += fi.x;
    f(i, 1) += fi.y;
    f(i, 2) += fi.z;
    if constexpr (Friction) {
      t(i, 0) += ti.x;
      t(i, 1) += ti.y;
      t(i, 2) += ti.z;
    }
  }
};

}  // namespace silodem
