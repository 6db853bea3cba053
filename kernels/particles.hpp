// Grain state as a struct of Views.
#pragma once

#include <string>

#include "types.hpp"

namespace silodem {

// Wall tangential springs: one per grain per wall feature, (grain, feature, component).
using WallSpringView = Kokkos::View<stored_real** [3], MemSpace>;

struct Particles {
  int count = 0;  // grains; the arrays may be longer (Engine::add_grains keeps room)
  StateView position;
  StateView velocity;
  StateView angular_velocity;
  VectorView force;
  VectorView torque;
  StateScalarView radius;
  ScalarView inv_mass;
  ScalarView inv_inertia;
  IdView id;
  IndexView replica;            // the ensemble member the grain belongs to (0 when alone)
  StateView position_at_build;  // where the list was built: the skin criterion and the binning
  WallSpringView wall_spring;

  Particles() = default;
  Particles(const std::string& prefix, int n, int wall_features)
      : count(n),
        position(prefix + "position", n),
        velocity(prefix + "velocity", n),
        angular_velocity(prefix + "angular_velocity", n),
        force(prefix + "force", n),
        torque(prefix + "torque", n),
        radius(prefix + "radius", n),
        inv_mass(prefix + "inv_mass", n),
        inv_inertia(prefix + "inv_inertia", n),
        id(prefix + "id", n),
        replica(prefix + "replica", n),
        position_at_build(prefix + "position_at_build", n),
        wall_spring(prefix + "wall_spring", n, wall_features > 0 ? wall_features : 1) {}
};

// dst's grain i becomes a copy of src's grain o, every per-grain array.
KOKKOS_INLINE_FUNCTION void copy_grain(const Particles& src, int o, const Particles& dst, int i) {
  const int nf = static_cast<int>(src.wall_spring.extent(1));
  for (int a = 0; a < 3; ++a) {
    dst.position(i, a) = src.position(o, a);
    dst.velocity(i, a) = src.velocity(o, a);
    dst.angular_velocity(i, a) = src.angular_velocity(o, a);
    dst.force(i, a) = src.force(o, a);
    dst.torque(i, a) = src.torque(o, a);
    dst.position_at_build(i, a) = src.position_at_build(o, a);
    for (int f = 0; f < nf; ++f) dst.wall_spring(i, f, a) = src.wall_spring(o, f, a);
  }
  dst.radius(i) = src.radius(o);
  dst.inv_mass(i) = src.inv_mass(o);
  dst.inv_inertia(i) = src.inv_inertia(o);
  dst.id(i) = src.id(o);
  dst.replica(i) = src.replica(o);
}

// dst(i) = src(perm(i)) for every per-grain array.
inline void permute_into(const ExecSpace& exec, const Particles& src, const Particles& dst,
                         const IndexView& perm) {
  Kokkos::parallel_for(
      "silodem::permute_particles", Range(exec, 0, src.count),
      KOKKOS_LAMBDA(const int i) { copy_grain(src, perm(i), dst, i); });
}

}  // namespace silodem
