// Velocity-Verlet translation and rotation (spheres need no orientation). The closing
// half-kick is fused into the wall kernel (wall_forces.hpp).
#pragma once

#include "particles.hpp"

namespace silodem {

// Opening half-kick and drift of velocity Verlet. Also resets the force to gravity, ready for
// accumulation, and returns the largest squared displacement since the last list build, so
// the skin criterion costs no pass of its own.
struct KickDrift {
  Particles p;
  Vec3 gravity;
  real dt;

  KOKKOS_INLINE_FUNCTION void operator()(const int i, real& max_d2) const {
    const real half_dt = 0.5 * dt;
    const real inv_m = p.inv_mass(i);
    Vec3 v = load(p.velocity, i) + (half_dt * inv_m) * load(p.force, i);
    Vec3 w = load(p.angular_velocity, i) + (half_dt * p.inv_inertia(i)) * load(p.torque, i);
    const Vec3 x = load(p.position, i) + dt * v;
    store(p.velocity, i, v);
    store(p.angular_velocity, i, w);
    store(p.position, i, x);
    store(p.force, i, (1.0 / inv_m) * gravity);
    store(p.torque, i, Vec3{0, 0, 0});
    const real d2 = norm2(x - load(p.position_at_build, i));
    if (d2 > max_d2) max_d2 = d2;
  }
};

}  // namespace silodem
