// What the discharge protocol needs from the time loop, on the device: crossings of the
// detection plane and grains that reach the re-injection plane (in the drift), and the
// perturbation's drive (at both half-kicks). The host reads the counters in batches.
#pragma once

#include <cstdint>

#include "perturb_drive.hpp"
#include "system.hpp"
#include "types.hpp"

namespace silodem {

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
  PerturbDriveLaw drive;   // the box is the quasi-2D region: planar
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
    r.drive.vz = q.vz;
    r.drive.horizontal = q.horizontal;
    r.drive.planar = q.cylindrical ? 0 : 1;
    r.drive.force_limited = q.drive == PerturbDrive::force_limited ? 1 : 0;
    r.drive.max_force_weights = q.max_force_weights;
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
  // The step being computed, counted by the ensemble: that of the drift, and of the opening
  // kick whose key the drive takes (a closing kick takes the next step's).
  long long step = 0;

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

  // The drive at a half-kick of time t_n, for a grain of replica r at x (its position at t_n)
  // whose velocity the half-kick of length half_dt has just made v. `step` is the step whose
  // opening kick happens at t_n: the closing kick before it takes the same key, and so the
  // same target.
  KOKKOS_INLINE_FUNCTION void drive(int r, Vec3 x, ParticleId id, real half_dt, Vec3 gravity,
                                    Vec3& v) const {
    const PerturbationRegion& q = planes(r).perturb;
    if (!q.active || !q.contains(x)) return;
    const std::uint64_t key =
        mix64(q.seed ^ mix64(static_cast<std::uint64_t>(step + planes(r).step_offset)));
    q.drive.pull(q.drive.target(key, id), half_dt, gravity, v);
  }
};

}  // namespace silodem
