// The perturbation's drive (SPEC §4, protocol.perturb_drive): the target velocity of a grain
// in the region, and how a half-kick's velocity is pulled towards it. A force acting at time
// t_n is split over the two half-kicks of velocity Verlet that happen there (the closing one
// of step n-1, the opening one of step n); the drive is split the same way, both halves with
// the same target (silo_hooks.hpp picks the key).
#pragma once

#include <cstdint>

#include "types.hpp"

namespace silodem {

// Counter-based random numbers: a pure function of (key, grain id, stream), so that the
// perturbation does not depend on thread scheduling, grain order or a stored generator state.
KOKKOS_FORCEINLINE_FUNCTION std::uint64_t mix64(std::uint64_t z) {
  z += 0x9E3779B97F4A7C15ull;
  z = (z ^ (z >> 30)) * 0xBF58476D1CE4E5B9ull;
  z = (z ^ (z >> 27)) * 0x94D049BB133111EBull;
  return z ^ (z >> 31);
}
// Uniform in [-1, 1).
KOKKOS_FORCEINLINE_FUNCTION real uniform_pm1(std::uint64_t key, ParticleId id, int stream) {
  const std::uint64_t h = mix64(key ^ mix64(static_cast<std::uint64_t>(id) * 4 + stream));
  return static_cast<real>(h >> 11) * (2.0 / 9007199254740992.0) - 1.0;
}

struct PerturbDriveLaw {
  real vz = 0;          // target vertical velocity (up)
  real horizontal = 0;  // horizontal targets uniform in [-horizontal, horizontal]
  int planar = 0;       // quasi-2D: no velocity across the gap (target vy = 0)
  int force_limited = 0;
  real max_force_weights = 0;  // force_limited: kappa

  KOKKOS_INLINE_FUNCTION Vec3 target(std::uint64_t key, ParticleId id) const {
    return {horizontal * uniform_pm1(key, id, 0),
            planar ? real(0) : horizontal * uniform_pm1(key, id, 1), vz};
  }

  // One half-kick's share, after the half-kick added (dt/2) F/m: kinematic sets the target;
  // force_limited moves each component towards it by at most kappa |g| dt/2. Reached, it is
  // the target to the bit, so a free grain drifts by exactly target dt.
  KOKKOS_INLINE_FUNCTION void pull(Vec3 t, real half_dt, Vec3 gravity, Vec3& v) const {
    if (!force_limited) {
      v = t;
      return;
    }
    const real step = max_force_weights * norm(gravity) * half_dt;
    v = {toward(v.x, t.x, step), toward(v.y, t.y, step), toward(v.z, t.z, step)};
  }

  KOKKOS_FORCEINLINE_FUNCTION static real toward(real v, real t, real step) {
    const real d = t - v;
    return d > step ? v + step : (d < -step ? v - step : t);
  }
};

}  // namespace silodem
