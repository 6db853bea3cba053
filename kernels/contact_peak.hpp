// Per replica, the deepest contact and the largest normal contact force that the force passes
// have seen while its perturbation is on (ReplicaPhysics::perturbing) since the host last reset
// them: what a perturbation does to the contacts it loads (avalanches.csv), read once per
// perturbation, never per step. A maximum does not depend on the order in which the contacts
// are seen, so the record is the same at any thread count, and nothing reads it back into the
// state (as DeepContactWatch).
#pragma once

#include "types.hpp"

namespace silodem {

enum ContactPeakEntry : int { peak_overlap = 0, peak_force_per_mass = 1, contact_peak_entries = 2 };

struct ContactPeakWatch {
  // Per replica: overlap over the smaller radius, normal force over the lighter grain's mass
  // (m/s^2). Empty (no silo): nothing is watched.
  Kokkos::View<real* [contact_peak_entries], Kokkos::LayoutRight, MemSpace> peak;

  // A touching contact of replica r: overlap, the smaller radius, the signed normal force and
  // the larger inverse mass of the two. Reads first: the atomic only when it is a new peak.
  KOKKOS_INLINE_FUNCTION void see(int r, real overlap, real r_small, real fn,
                                  real inv_m_light) const {
    if (peak.data() == nullptr) return;
    // The division only for a contact within rounding of the peak: one that fails this test
    // has a ratio below the peak, so the maximum of the ratios is the same whatever the order.
    const real bar = peak(r, peak_overlap);
    constexpr real below = 1 - 8 * Kokkos::Experimental::epsilon_v<real>;
    if (overlap > bar * r_small * below) {
      const real rel = overlap / r_small;
      if (rel > bar) Kokkos::atomic_max(&peak(r, peak_overlap), rel);
    }
    const real a = fn * inv_m_light;
    if (a > peak(r, peak_force_per_mass)) Kokkos::atomic_max(&peak(r, peak_force_per_mass), a);
  }
};

}  // namespace silodem
