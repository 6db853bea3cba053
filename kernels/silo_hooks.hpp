// What the discharge protocol needs from the time loop, evaluated inside the drift on the
// device: crossings of the detection plane, grains that reach the re-injection plane, and the
// imposed velocities of the perturbation. The host reads the counters in batches.
#pragma once

#include <cstdint>

#include "system.hpp"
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

enum SiloCounter : int {
  crossings_down = 0,      // grains that crossed the detection plane downwards
  crossings_up = 1,        // ... upwards (bounces in the outlet)
  last_crossing_step = 2,  // step of the latest crossing either way, -1 if none
  reinject_count = 3,      // grains that reached the re-injection plane since the last reset
  silo_counter_count = 4
};

// Per replica: the counters above. Row-major on every backend, so that one replica's row is
// contiguous and copies to the host as it is.
using CounterView = Kokkos::View<long long* [silo_counter_count], Kokkos::LayoutRight, MemSpace>;
using ReinjectIdView = Kokkos::View<ParticleId**, Kokkos::LayoutRight, MemSpace>;

struct PerturbationRegion {
  int active = 0;
  int cylindrical = 0;   // 0: box |x - cx| <= half_width; 1: radius <= half_width
  Vec3 center{0, 0, 0};  // horizontal centre; z ignored
  real half_width = 0;
  real z_low = 0, z_high = 0;
  real vz = 0;             // imposed vertical velocity (up)
  real horizontal = 0;     // horizontal velocities uniform in [-horizontal, horizontal]
  std::uint64_t seed = 0;  // with the step, the key of the random velocities

  // The region's shape and bounds, whether or not it is active.
  static PerturbationRegion from(const PerturbationSpec& q) {
    PerturbationRegion r;
    r.active = q.active ? 1 : 0;
    r.cylindrical = q.cylindrical ? 1 : 0;
    r.center = {static_cast<real>(q.center[0]), static_cast<real>(q.center[1]),
                static_cast<real>(q.center[2])};
    r.half_width = q.half_width;
    r.z_low = q.z_low;
    r.z_high = q.z_high;
    r.vz = q.vz;
    r.horizontal = q.horizontal;
    r.seed = q.seed;
    return r;
  }
  KOKKOS_INLINE_FUNCTION bool contains(Vec3 x) const {
    if (x.z < z_low || x.z > z_high) return false;
    const real dx = x.x - center.x, dy = x.y - center.y;
    return cylindrical ? dx * dx + dy * dy <= half_width * half_width
                       : Kokkos::fabs(dx) <= half_width;
  }
};

// Where one replica's protocol watches and acts.
struct SiloPlaneSet {
  long long step_offset = 0;  // the replica's step less the ensemble's (Engine::step_count)
  real detector_z = 0;
  real reinject_z = 0;
  PerturbationRegion perturb;
};

struct SiloHooks {
  Kokkos::View<SiloPlaneSet*, MemSpace> planes;  // per replica
  CounterView counters;                          // per replica
  // Per replica: ids of grains that reached the re-injection plane, reinject_count of them.
  ReinjectIdView reinject_ids;
  long long step = 0;  // the step being computed, counted by the ensemble

  // A grain of replica r moved from height z_old to z_new in one drift: count what it crossed.
  KOKKOS_INLINE_FUNCTION void crossings(int r, ParticleId id, real z_old, real z_new) const {
    const SiloPlaneSet& s = planes(r);
    const long long own_step = step + s.step_offset;
    if (z_old > s.detector_z && z_new <= s.detector_z) {
      Kokkos::atomic_inc(&counters(r, crossings_down));
      Kokkos::atomic_max(&counters(r, last_crossing_step), own_step);
    } else if (z_old <= s.detector_z && z_new > s.detector_z) {
      Kokkos::atomic_inc(&counters(r, crossings_up));
      Kokkos::atomic_max(&counters(r, last_crossing_step), own_step);
    }
    if (z_old >= s.reinject_z && z_new < s.reinject_z) {
      const long long k = Kokkos::atomic_fetch_add(&counters(r, reinject_count), 1LL);
      if (k < static_cast<long long>(reinject_ids.extent(1))) reinject_ids(r, k) = id;
    }
  }

  // Inside the perturbation region, the grain takes the imposed velocity.
  KOKKOS_INLINE_FUNCTION bool perturbed(int r, Vec3 x, ParticleId id, Vec3& v) const {
    const PerturbationRegion& q = planes(r).perturb;
    if (!q.active || !q.contains(x)) return false;
    const std::uint64_t key =
        mix64(q.seed ^ mix64(static_cast<std::uint64_t>(step + planes(r).step_offset)));
    v = {q.horizontal * uniform_pm1(key, id, 0), q.horizontal * uniform_pm1(key, id, 1), q.vz};
    return true;
  }
};

}  // namespace silodem
