// How the force passes are laid out on the execution space: threads per block and vector
// lanes per grain. A layout changes no physics. Any layout but the default (Kokkos' block,
// one thread per grain) sums a grain's forces in another order, so results agree to round-off
// across layouts and bitwise within one.
#pragma once

#include <Kokkos_Core.hpp>

#include "types.hpp"

namespace silodem {

struct LaunchShape {
  int block = 0;  // threads per block of the pair and gather passes; 0: Kokkos' own choice
  int lanes = 1;  // vector lanes per grain in the gather
  bool ranged() const { return block == 0 && lanes == 1; }
  // Grains (or slots) per team. A host backend runs a team as one thread.
  int team_size() const {
    if (!on_device()) return 1;
    return (block > 0 ? block : 128) / lanes;
  }
  static constexpr bool on_device() { return !host_backend; }
};

using TeamMember = Teams::member_type;

// The item of a team thread when each takes one (a grain, a slot): team after team.
KOKKOS_INLINE_FUNCTION int team_thread_index(const TeamMember& member) {
  return member.league_rank() * member.team_size() + member.team_rank();
}

// f(i) for i in [0, count), one i per team thread: a flat loop with a chosen block size.
template <class F>
struct OnePerTeamThread {
  F f;
  int count;
  KOKKOS_INLINE_FUNCTION void operator()(const TeamMember& member) const {
    const int i = team_thread_index(member);
    if (i < count) f(i);
  }
};

inline Teams team_policy(const ExecSpace& exec, int count, const LaunchShape& shape) {
  const int team = shape.team_size();
  return Teams(exec, (count + team - 1) / team, team, shape.lanes);
}

}  // namespace silodem
