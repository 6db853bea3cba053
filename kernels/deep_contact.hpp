// A contact deeper than the blow-up watch allows, seen on the device by the force passes at any
// step, so that one shorter than the check interval (two grains driven through each other in a
// few steps) is not missed. The kick-drift reduction of the next step reports it to the host.
#pragma once

#include "types.hpp"

namespace silodem {

struct DeepContactWatch {
  static constexpr unsigned long long none = ~0ull;
  // The pair seen, as (id_a << 32 | id_b), id_b all ones for a wall; the smallest key wins, so
  // what is reported does not depend on the thread order.
  Kokkos::View<unsigned long long, MemSpace> seen;
  real max_overlap = Kokkos::Experimental::infinity_v<real>;  // of the smaller radius

  KOKKOS_INLINE_FUNCTION static unsigned long long key(ParticleId a, ParticleId b) {
    const unsigned long long lo = b < 0 ? 0xffffffffull : static_cast<unsigned long long>(b) & 0x7fffffffull;
    return ((static_cast<unsigned long long>(a) & 0x7fffffffull) << 32) | lo;
  }
  // ids(): the pair's ids, read only for a contact that is too deep (off the hot path).
  template <class Ids>
  KOKKOS_INLINE_FUNCTION void check(real overlap, real r_small, const Ids& ids) const {
    if (overlap > max_overlap * r_small && seen.data() != nullptr) {
      const auto [a, b] = ids();
      Kokkos::atomic_min(&seen(), key(a, b));
    }
  }
};

}  // namespace silodem
