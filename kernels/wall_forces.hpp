// Grain-wall contacts. Each grain is one work item, so wall forces need no scatter; the loop
// that calls them (integrator.hpp) also gathers the pair forces and kicks.
#pragma once

#include "contact_law.hpp"
#include "contact_peak.hpp"
#include "deep_contact.hpp"
#include "particles.hpp"
#include "replicas.hpp"
#include "walls.hpp"

namespace silodem {

// Every wall of a scene, grouped by type so that a type the scene lacks costs one empty loop.
// Wall features are numbered planes, rectangles, cylinders, then two per floor. Each replica of
// an ensemble has its own walls of the same types and counts: the n_* of replica r are at
// r * n_* ... in each array.
struct WallSet {
  Kokkos::View<PlaneWall*, MemSpace> planes;
  Kokkos::View<RectangleWall*, MemSpace> rectangles;
  Kokkos::View<CylinderWall*, MemSpace> cylinders;
  Kokkos::View<FloorWithHoleWall*, MemSpace> floors;
  int n_planes = 0, n_rectangles = 0, n_cylinders = 0, n_floors = 0;

  KOKKOS_INLINE_FUNCTION int feature_count() const {
    return n_planes + n_rectangles + n_cylinders + 2 * n_floors;
  }
  KOKKOS_INLINE_FUNCTION int floor_feature(int k, int feature) const {
    return n_planes + n_rectangles + n_cylinders + 2 * k + feature;
  }
  // Calls f(centre-to-surface distance) for every wall feature: what the blow-up watch looks
  // at, off the force path.
  template <class F>
  KOKKOS_INLINE_FUNCTION void for_each_distance(Vec3 x, int r, F&& f) const {
    for (int k = 0; k < n_planes; ++k) f(planes(r * n_planes + k).proximity(x).distance);
    for (int k = 0; k < n_rectangles; ++k)
      f(rectangles(r * n_rectangles + k).proximity(x).distance);
    for (int k = 0; k < n_cylinders; ++k) f(cylinders(r * n_cylinders + k).proximity(x).distance);
    for (int k = 0; k < n_floors; ++k) {
      const FloorWithHoleWall& fl = floors(r * n_floors + k);
      for (int q = 0; q < fl.feature_count(); ++q) f(fl.proximity(x, q).distance);
    }
  }
};

struct WallContact {
  real overlap;
  Vec3 n;
  real arm;
  Vec3 v_rel;
};

KOKKOS_FORCEINLINE_FUNCTION bool wall_contact(const WallProximity& w, real r, Vec3 v, Vec3 omega,
                                              WallContact& c) {
  if (w.distance >= r) return false;
  c.overlap = r - w.distance;
  c.n = w.normal;
  c.arm = w.distance > 0 ? w.distance : 0;
  c.v_rel = v - c.arm * cross(omega, c.n);
  return true;
}

// All wall contacts of one grain: adds their forces and torques and keeps the wall springs.
template <bool Friction>
struct WallContacts {
  Particles p;
  WallSet walls;
  ReplicaTable replicas;
  bool advance_springs;  // false: forces at this instant, no spring moves (dt = 0)
  DeepContactWatch deep;
  ContactPeakWatch peak;

  // History of a wall contact that is not (or no longer) touching: gone. Written only when
  // there is something to erase, so that grains far from walls cost a read, not a write.
  KOKKOS_FORCEINLINE_FUNCTION void clear_spring(const int i, int feature) const {
    if (p.wall_spring(i, feature, 0) != 0 || p.wall_spring(i, feature, 1) != 0 ||
        p.wall_spring(i, feature, 2) != 0)
      for (int a = 0; a < 3; ++a) p.wall_spring(i, feature, a) = 0;
  }

  struct Law {
    HertzMindlin<Friction> law;
    real spring_dt;
    int rep, perturbing;
  };

  KOKKOS_FORCEINLINE_FUNCTION void apply(const Law& l, const int i, int feature,
                                         const WallProximity& w, Vec3 v, Vec3 omega, real r,
                                         real m_eff, Vec3& f, Vec3& t) const {
    WallContact c;
    if (!wall_contact(w, r, v, omega, c)) {
      if constexpr (Friction) clear_spring(i, feature);
      return;
    }
    deep.check(c.overlap, r, i, -1);
    Vec3 spring{0, 0, 0};
    if constexpr (Friction)
      spring = {p.wall_spring(i, feature, 0), p.wall_spring(i, feature, 1),
                p.wall_spring(i, feature, 2)};
    const ContactForce cf = l.law(c.overlap, c.n, c.v_rel, r, m_eff, spring, l.spring_dt);
    if (l.perturbing) peak.see(l.rep, c.overlap, r, cf.fn, p.inv_mass(i));
    f += cf.normal + cf.tangential;
    if constexpr (Friction) {
      // The law may rotate or cap the spring; a look at this instant must leave it as it was.
      if (advance_springs) {
        p.wall_spring(i, feature, 0) = spring.x;
        p.wall_spring(i, feature, 1) = spring.y;
        p.wall_spring(i, feature, 2) = spring.z;
      }
      t -= c.arm * cross(c.n, cf.tangential);
    }
  }

  // A wall out of reach (its cheap bound says so) costs no proximity query.
  template <class Wall>
  KOKKOS_FORCEINLINE_FUNCTION void one(const Law& l, const int i, int feature, const Wall& w,
                                       Vec3 x, Vec3 v, Vec3 omega, real r, real m, Vec3& f,
                                       Vec3& t) const {
    if (w.may_touch(x, r))
      apply(l, i, feature, w.proximity(x), v, omega, r, m, f, t);
    else if constexpr (Friction)
      clear_spring(i, feature);
  }

  KOKKOS_INLINE_FUNCTION Law law_of(const int rep) const {
    const ReplicaPhysics& rp = replicas(rep);
    return {HertzMindlin<Friction>(rp.wall_law), advance_springs ? rp.dt : real(0), rep,
            rp.perturbing};
  }

  // Feature q alone (numbered as in WallSet), for lanes that share one grain's walls; the
  // same arithmetic as the loop below.
  KOKKOS_INLINE_FUNCTION void feature(const int i, const int rep, const int q, Vec3 x, Vec3 v,
                                      Vec3 omega, real r, real m, Vec3& f, Vec3& t) const {
    const Law l = law_of(rep);
    int k = q;
    if (k < walls.n_planes)
      return one(l, i, q, walls.planes(rep * walls.n_planes + k), x, v, omega, r, m, f, t);
    k -= walls.n_planes;
    if (k < walls.n_rectangles)
      return one(l, i, q, walls.rectangles(rep * walls.n_rectangles + k), x, v, omega, r, m, f, t);
    k -= walls.n_rectangles;
    if (k < walls.n_cylinders)
      return one(l, i, q, walls.cylinders(rep * walls.n_cylinders + k), x, v, omega, r, m, f, t);
    k -= walls.n_cylinders;
    const FloorWithHoleWall fl = walls.floors(rep * walls.n_floors + k / 2);
    const int edge = k % 2;
    if (edge < (fl.may_touch(x, r) ? fl.feature_count() : 0))
      apply(l, i, q, fl.proximity(x, edge), v, omega, r, m, f, t);
    else if constexpr (Friction)
      clear_spring(i, q);
  }

  // Grain i of replica rep.
  KOKKOS_INLINE_FUNCTION void operator()(const int i, const int rep, Vec3 x, Vec3 v, Vec3 omega,
                                         real r, real m, Vec3& f, Vec3& t) const {
    const Law l = law_of(rep);
    int feature = 0;
    for (int k = 0; k < walls.n_planes; ++k, ++feature)
      one(l, i, feature, walls.planes(rep * walls.n_planes + k), x, v, omega, r, m, f, t);
    for (int k = 0; k < walls.n_rectangles; ++k, ++feature)
      one(l, i, feature, walls.rectangles(rep * walls.n_rectangles + k), x, v, omega, r, m, f, t);
    for (int k = 0; k < walls.n_cylinders; ++k, ++feature)
      one(l, i, feature, walls.cylinders(rep * walls.n_cylinders + k), x, v, omega, r, m, f, t);
    for (int k = 0; k < walls.n_floors; ++k) {
      const FloorWithHoleWall fl = walls.floors(rep * walls.n_floors + k);
      const int nf = fl.may_touch(x, r) ? fl.feature_count() : 0;
      for (int q = 0; q < 2; ++q, ++feature) {
        if (q < nf) {
          apply(l, i, feature, fl.proximity(x, q), v, omega, r, m, f, t);
        } else if constexpr (Friction) {
          clear_spring(i, feature);
        }
      }
    }
  }
};

}  // namespace silodem
