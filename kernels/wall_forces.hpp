// Grain-wall contacts, fused with the closing half-kick of velocity Verlet: each grain is one
// work item, so wall forces need no scatter and the force is read and written once.
#pragma once

#include "contact_law.hpp"
#include "particles.hpp"
#include "walls.hpp"

namespace silodem {

// Every wall of a scene, grouped by type so that a type the scene lacks costs one empty loop.
// Wall features are numbered planes, rectangles, cylinders, then two per floor.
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
};

struct WallContact {
  real overlap;
  Vec3 n;
  real arm;
  Vec3 v_rel;
};

KOKKOS_INLINE_FUNCTION bool wall_contact(const WallProximity& w, real r, Vec3 v, Vec3 omega,
                                         WallContact& c) {
  if (w.distance >= r) return false;
  c.overlap = r - w.distance;
  c.n = w.normal;
  c.arm = w.distance > 0 ? w.distance : 0;
  c.v_rel = v - c.arm * cross(omega, c.n);
  return true;
}

template <bool Friction>
struct WallForcesAndKick {
  Particles p;
  WallSet walls;
  HertzMindlin<Friction> law;
  real spring_dt;  // dt, or 0 when forces are evaluated without advancing time
  real half_dt;    // 0.5 dt, or 0 for a force evaluation without kick

  KOKKOS_INLINE_FUNCTION void apply(const int i, int feature, const WallProximity& w, Vec3 v,
                                    Vec3 omega, real r, real m_eff, Vec3& f, Vec3& t) const {
    WallContact c;
    if (!wall_contact(w, r, v, omega, c)) {
      if constexpr (Friction)
        for (int a = 0; a < 3; ++a) p.wall_spring(i, feature, a) = 0;
      return;
    }
    Vec3 spring{0, 0, 0};
    if constexpr (Friction)
      spring = {p.wall_spring(i, feature, 0), p.wall_spring(i, feature, 1),
                p.wall_spring(i, feature, 2)};
    const ContactForce cf = law(c.overlap, c.n, c.v_rel, r, m_eff, spring, spring_dt);
    f += cf.normal + cf.tangential;
    if constexpr (Friction) {
      p.wall_spring(i, feature, 0) = spring.x;
      p.wall_spring(i, feature, 1) = spring.y;
      p.wall_spring(i, feature, 2) = spring.z;
      t -= c.arm * cross(c.n, cf.tangential);
    }
  }

  KOKKOS_INLINE_FUNCTION void operator()(const int i) const {
    const Vec3 x = load(p.position, i), v = load(p.velocity, i),
               omega = load(p.angular_velocity, i);
    const real r = p.radius(i);
    const real inv_m = p.inv_mass(i);
    const real m = 1.0 / inv_m;
    Vec3 f = load(p.force, i), t = load(p.torque, i);
    int feature = 0;
    for (int k = 0; k < walls.n_planes; ++k, ++feature)
      apply(i, feature, walls.planes(k).proximity(x), v, omega, r, m, f, t);
    for (int k = 0; k < walls.n_rectangles; ++k, ++feature)
      apply(i, feature, walls.rectangles(k).proximity(x), v, omega, r, m, f, t);
    for (int k = 0; k < walls.n_cylinders; ++k, ++feature)
      apply(i, feature, walls.cylinders(k).proximity(x), v, omega, r, m, f, t);
    for (int k = 0; k < walls.n_floors; ++k) {
      const FloorWithHoleWall fl = walls.floors(k);
      const int nf = fl.feature_count();
      for (int q = 0; q < 2; ++q, ++feature) {
        if (q < nf) {
          apply(i, feature, fl.proximity(x, q), v, omega, r, m, f, t);
        } else if constexpr (Friction) {
          for (int a = 0; a < 3; ++a) p.wall_spring(i, feature, a) = 0;
        }
      }
    }
    store(p.force, i, f);
    store(p.torque, i, t);
    if (half_dt != 0) {
      store(p.velocity, i, v + (half_dt * inv_m) * f);
      store(p.angular_velocity, i, omega + (half_dt * p.inv_inertia(i)) * t);
    }
  }
};

}  // namespace silodem
