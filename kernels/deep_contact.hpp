// A contact deeper than the blow-up watch allows, seen on the device by the force passes at any
// step, so that one shorter than the check interval (two grains driven through each other in a
// few steps) is not missed. The kick-drift of the next step puts it in the drift watch, and the
// host reports it at its next look, before any re-sort (integrator.hpp, Engine::advance).
#pragma once

#include "types.hpp"

namespace silodem {

struct DeepContactWatch {
  static constexpr unsigned long long none = ~0ull;
  // The pair seen, as grain indices (i << 32 | j), j all ones for a wall; the smallest key
  // wins, so what is reported does not depend on the thread order. Indices, not ids: ids
  // repeat across the replicas of an ensemble, and no re-sort happens before the report.
  Kokkos::View<unsigned long long, MemSpace> seen;
  real max_overlap = Kokkos::Experimental::infinity_v<real>;  // of the smaller radius

  KOKKOS_INLINE_FUNCTION static unsigned long long key(int i, int j) {
    const unsigned long long lo = j < 0 ? 0xffffffffull : static_cast<unsigned long long>(j);
    return (static_cast<unsigned long long>(i) << 32) | lo;
  }
  // j = -1 for a wall.
  KOKKOS_INLINE_FUNCTION void check(real overlap, real r_small, int i, int j) const {
    if (overlap > max_overlap * r_small && seen.data() != nullptr)
      Kokkos::atomic_min(&seen(), key(i, j));
  }
};

}  // namespace silodem
